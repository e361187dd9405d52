#!/usr/bin/env bash
# The main job: installs what is missing, builds, and runs the simulated closed loop
# (`servo demo`: valii-sim over a pseudo-terminal, synthetic camera, vision, real-time control).
# Extra arguments go to `servo`, e.g. `tools/run.sh demo --duration 20 --out /tmp/run1`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
cargo build --release --quiet --workspace --bins
if [ $# -eq 0 ]; then set -- demo; fi
exec "${CARGO_TARGET_DIR:-target}/release/servo" "$@"
