#!/usr/bin/env bash
# The whole test suite: installs what is missing, builds every binary (the end-to-end tests start
# real processes), then runs every test of the workspace, with cargo-nextest where the machine
# has it (as this project's machines and CI do), else with cargo test. One profile (release)
# serves the binaries, the tests and `servo demo`, so nothing is built twice.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
# One build of everything the tests need (the binaries they start, the test binaries, the
# examples cargo test builds too), so that the two cores stay busy to the end of it.
cargo build --release --workspace --bins --tests --examples
if cargo nextest --version >/dev/null 2>&1; then
    # Every test in a process of its own, two at a time on two cores (.config/nextest.toml).
    cargo nextest run --release --workspace --no-fail-fast
else
    echo "tools/test.sh: cargo-nextest is not installed: cargo test runs the test binaries one after another (slower; \`cargo install --locked cargo-nextest\` to have it)"
    cargo test --release --workspace --no-fail-fast
fi
