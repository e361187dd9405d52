#!/usr/bin/env bash
# The whole test suite: installs what is missing, builds every binary (the end-to-end tests start
# real processes), then runs every test of the workspace. One profile (release) serves the
# binaries, the tests and `servo demo`, so nothing is built twice.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
cargo build --release --workspace --bins
cargo test --release --workspace --no-fail-fast
