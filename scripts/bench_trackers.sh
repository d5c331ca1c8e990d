#!/usr/bin/env bash
# Every tracker variant frame-to-frame on one sequence: ATE / RPE / median ms per frame / failures, as a
# Markdown table (issue 3's accuracy table, docs/results.md).
#   scripts/bench_trackers.sh SEQ_DIR [OUT_DIR] [TRACKER ...]
# Without TRACKER arguments: every name `rgbdslam run --list-trackers` prints except the brute-force (bf)
# variants, whose results are bit-identical to the kdtree ones (test_registration checks it) and which are
# 10-100x slower; name them explicitly to time them (MAX_FRAMES limits the frames). Runs use --no-backend
# unless RUN_FLAGS says otherwise.
set -euo pipefail
cd "$(dirname "$0")/.."
seq=${1:?usage: bench_trackers.sh SEQ_DIR [OUT_DIR] [TRACKER ...]}
out=${2:-out/trackers/$(basename "$seq")}
shift $(( $# > 1 ? 2 : 1 ))
bin=build/bin/rgbdslam
[ -x "$bin" ] || { echo "build first: cmake --preset release && cmake --build --preset release" >&2; exit 1; }
if [ $# -gt 0 ]; then trackers=("$@"); else mapfile -t trackers < <("$bin" run --list-trackers | awk '{print $1}' | grep -v -- '-bf$'); fi
mkdir -p "$out"
printf '| tracker | ATE rmse [m] | RPE trans [m/s] | RPE rot [deg/s] | median ms/frame | failures |\n|---|---|---|---|---|---|\n'
for t in "${trackers[@]}"; do
  dir="$out/$t"
  # Odometry alone (the back-end would only re-optimise the same poses when no loop is found); RUN_FLAGS overrides.
  read -r -a extra <<< "${RUN_FLAGS:---no-backend}"
  [ -n "${MAX_FRAMES:-}" ] && extra+=(--max-frames "$MAX_FRAMES")
  if ! "$bin" run --dataset "$seq" --tracker "$t" --out "$dir" --quiet "${extra[@]}" > "$dir.log" 2>&1; then
    printf '| %s | run failed, see %s.log | | | | |\n' "$t" "$dir"; continue
  fi
  python3 - "$dir/run.json" "$t" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
def get(*keys):
    v = d
    for k in keys:
        if not isinstance(v, dict) or k not in v: return float('nan')
        v = v[k]
    return v
fails = d.get('tracking_failures', 0)
fails = len(fails) if isinstance(fails, list) else fails
print('| %s | %.4f | %.4f | %.3f | %.1f | %s |' % (sys.argv[2], get('ate', 'rmse'), get('rpe', 'trans', 'rmse'),
      get('rpe', 'rot_deg', 'rmse'), get('timing', 'median_ms_per_frame'), fails))
PY
done
