#!/usr/bin/env bash
# Seed 000 Table 1 / Fig. 9-12 sweep: photogeometric (alpha 0.8) point-to-point Horn ICP, 20 iterations always run,
# on consecutive frame pairs of a TUM-layout dataset, for N = 1024..16384 landmarks, representatives sqrt(N),
# 2 sqrt(N), 128, 256, and the backends bf, rbc-exact, rbc-approx (the paper's partition and, as an extension,
# list overlap 0.35), kdtree. Every run writes the bench's --json; the table is printed from those files with jq.
#
#   scripts/bench_icp_sweep.sh [DATASET] [OUT_DIR] [PAIRS] [BF_PAIRS]
#
# Defaults: ../shared/data/tum_fr1_rpy_100, /tmp/bench_icp_sweep, 20 pairs, and 3 pairs for brute force at
# N >= 8192 (quadratic; 16384 landmarks take seconds per pair). Set SKIP_RUNS=1 to only re-print the table.
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
dataset="${1:-$here/../shared/data/tum_fr1_rpy_100}"
out="${2:-/tmp/bench_icp_sweep}"
pairs="${3:-20}"
bf_pairs="${4:-3}"
bin="${RGBDSLAM_BIN:-$here/build/bin/rgbdslam}"
command -v jq >/dev/null || { echo "bench_icp_sweep: jq is required" >&2; exit 1; }
mkdir -p "$out"

run() {  # run NAME ARGS...: one bench, JSON into $out/NAME.json
  local name="$1"; shift
  [[ "${SKIP_RUNS:-0}" == 1 ]] && return 0
  "$bin" bench icp --dataset "$dataset" --iterations 20 --json "$out/$name.json" "$@" >/dev/null
}

sqrt_n() { awk -v n="$1" 'BEGIN { printf "%d", int(sqrt(n) + 0.5) }'; }

for n in 1024 2048 4096 8192 16384; do
  s=$(sqrt_n "$n")
  reps=$(printf '%s\n' "$s" "$((2 * s))" 128 256 | awk '!seen[$0]++')
  p=$pairs
  (( n >= 8192 )) && p=$bf_pairs
  run "bf_${n}" --landmarks "$n" --nn bf --pairs "$p"
  run "kdtree_${n}" --landmarks "$n" --nn kdtree --pairs "$pairs"
  for r in $reps; do
    run "rbc-exact_${n}_${r}" --landmarks "$n" --nn rbc-exact --representatives "$r" --pairs "$pairs"
    run "rbc-approx_${n}_${r}" --landmarks "$n" --nn rbc-approx --representatives "$r" --pairs "$pairs"
  done
  run "rbc-approx-overlap_${n}_${s}" --landmarks "$n" --nn rbc-approx --representatives "$s" --overlap 0.35 \
    --pairs "$pairs"
done

echo "| landmarks | nn | R | overlap | pairs | construction ms | ms / iteration | total ms / pair (20 it.) | mapping error mm |"
echo "|---:|---|---:|---:|---:|---:|---:|---:|---:|"
for f in "$out"/*.json; do
  jq -r '"| \(.landmarks) | \(.nn) | \(if .nn == "bf" or .nn == "kdtree" then "-" else .representatives end) | \(.overlap * 100 | round / 100) | \(.pairs) | \(.construction_ms * 100 | round / 100) | \(.iteration_ms * 100 | round / 100) | \(.total_ms * 100 | round / 100) | \(.mapping_error_mm * 1000 | round / 1000) |"' "$f"
done | sort -t'|' -k2,2n -k3,3 -k5,5n -k4,4n
