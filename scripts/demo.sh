#!/usr/bin/env bash
# Installs the dependencies, builds rgbdslam and runs it on the built-in synthetic room scene:
# prints the ATE and writes trajectory.txt, run.json and plots to out/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cmake --preset release
cmake --build --preset release -j "$(nproc)" --target rgbdslam
./build/bin/rgbdslam run --dataset synthetic --out out/demo "$@"
