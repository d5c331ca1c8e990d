#!/usr/bin/env bash
# Builds the libFuzzer targets (preset `fuzz`: clang-16, ASan + UBSan) and runs each for SECONDS (default 60)
# in turn, starting from its seed corpus in fuzz/corpus/<target> (new inputs go to build-fuzz/corpus/<target>).
# Fails on the first crash, leak, sanitizer report, timeout or out-of-memory; the input is in build-fuzz/.
# Usage: scripts/fuzz.sh [SECONDS] [TARGET...]   (targets: list camera_yaml trajectory image ply config g2o)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-60}"
shift || true
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(list camera_yaml trajectory image ply config g2o)
command -v clang++-16 >/dev/null || { echo "fuzz.sh: clang++-16 missing (scripts/setup.sh installs it)"; exit 1; }
[ -f build-fuzz/build.ninja ] || cmake --preset fuzz >/dev/null
for t in "${targets[@]}"; do nice cmake --build build-fuzz -j2 --target "fuzz_$t"; done
for t in "${targets[@]}"; do
  mkdir -p "build-fuzz/corpus/$t" "build-fuzz/findings/$t"
  echo "fuzz.sh: fuzz_$t for ${seconds} s"
  (cd "build-fuzz/findings/$t" &&
   nice ../../bin/fuzz_"$t" -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 -max_len=65536 \
     -print_final_stats=1 "../../corpus/$t" "../../../fuzz/corpus/$t")
done
echo "fuzz.sh: no findings in ${#targets[@]} target(s), ${seconds} s each"
