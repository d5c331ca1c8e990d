#!/usr/bin/env bash
# ctest report_browser: `rgbdslam run` with the defaults writes OUT/report.html, `rgbdslam report A B` a comparison;
# tests/report_browser.mjs checks both in headless Chromium. Exit 77 (skip) with the reason when a tool is absent.
#   tests/report_browser.sh BUILD/bin/rgbdslam WORK_DIR THREE_DIR
set -euo pipefail
bin=$1 work=$2 three=$3
here=$(cd "$(dirname "$0")" && pwd)
command -v node >/dev/null || { echo "SKIP: node not installed (scripts/setup.sh installs nodejs)"; exit 77; }
command -v chromium >/dev/null || command -v chromium-browser >/dev/null ||
  { echo "SKIP: chromium not installed (scripts/setup.sh installs Debian's chromium)"; exit 77; }
[ -f "$three/build/three.module.js" ] || { echo "SKIP: three.js not installed in $three (run scripts/setup.sh)"; exit 77; }
rm -rf "$work"
mkdir -p "$work"
export RGBDSLAM_THREE_DIR=$three
"$bin" run --out "$work/run" --synthetic-frames 60 --quiet
[ -f "$work/run/report.html" ] || { echo "FAIL: rgbdslam run wrote no report.html"; exit 1; }
node "$here/report_browser.mjs" --html "$work/run/report.html" --shots "$work" --name report
"$bin" run --out "$work/run_icp" --synthetic-frames 60 --tracker icp-p2l-projective --no-backend --quiet --no-report
[ ! -f "$work/run_icp/report.html" ] || { echo "FAIL: --no-report still wrote report.html"; exit 1; }
"$bin" report "$work/run" "$work/run_icp" --out "$work/compare.html"
node "$here/report_browser.mjs" --html "$work/compare.html" --shots "$work" --name compare
