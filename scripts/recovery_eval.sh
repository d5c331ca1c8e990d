#!/usr/bin/env bash
# The numbers of docs/recovery.md: per-pair registration errors (bench_pairs) and whole-sequence ATE of
# `rgbdslam run` for the default tracker vs features+icp, with and without recovery, on the two TUM folders.
# Usage: scripts/recovery_eval.sh [BUILD_DIR] [OUT_DIR]   (needs bench_pairs and rgbdslam built)
set -euo pipefail
build=${1:-build}
out=${2:-/tmp/rgbdslam_recovery_eval}
data=$(cd "$(dirname "$0")/../../shared/data" && pwd)
mkdir -p "$out"
printf 'tracker:\n  robust:\n    recovery:\n      enabled: false\n' > "$out/no_recovery.yaml"
for seq in tum_fr1_360_5f tum_fr3_cabinet_kf58; do
  "$build/bin/bench_pairs" "$data/$seq" icp-p2l-projective features features+icp features+icp-sift
  for tracker in icp-p2l-projective features+icp features; do
    for rec in on off; do
      cfg=(); [[ $rec == off ]] && cfg=(--config "$out/no_recovery.yaml")
      mkdir -p "$out/$seq"
      dir="$out/$seq/$tracker-recovery-$rec"
      "$build/bin/rgbdslam" run --dataset "$data/$seq" --out "$dir" --tracker "$tracker" --quiet "${cfg[@]}" \
        > "$dir.log" 2>&1 || true
      python3 - "$dir/run.json" "$seq" "$tracker" "$rec" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
ate = j.get("ate", {}).get("rmse", float("nan"))
print(f"| {sys.argv[2]} | {sys.argv[3]} | {sys.argv[4]} | {ate:.4f} | {len(j['tracking_failures'])} | "
      f"{len(j.get('recovered_frames', []))} | {j['timing']['median_ms_per_frame']:.1f} |")
PY
    done
  done
done
