#!/usr/bin/env bash
# Per-frame stage times of two rgbdslam builds on one sequence, run alternately in this script (the baseline
# in the same script, as docs/mapping.md quotes them): medians from each run.json, then the median over runs
# and the ratio new / base.
#   scripts/compare_stages.sh BASE_BIN NEW_BIN [DATASET] [RUNS] [-- extra rgbdslam run flags]
# e.g. git worktree add --detach /tmp/base <rev> && cmake -S /tmp/base -B /tmp/base/build -G Ninja \
#        -DCMAKE_BUILD_TYPE=Release && cmake --build /tmp/base/build --target rgbdslam
#      scripts/compare_stages.sh /tmp/base/build/bin/rgbdslam build/bin/rgbdslam ../shared/data/tum_fr1_rpy_100 3
set -euo pipefail
if [[ $# -lt 2 ]]; then sed -n 2,8p "$0"; exit 2; fi
base=$1 new=$2 dataset=${3:-../shared/data/tum_fr1_rpy_100} runs=${4:-3}
shift $(( $# < 4 ? $# : 4 ))
[[ ${1:-} == -- ]] && shift
for bin in "$base" "$new"; do [[ -x $bin ]] || { echo "not an executable: $bin" >&2; exit 2; }; done
[[ -e $dataset || $dataset == synthetic* ]] || { echo "no dataset at $dataset" >&2; exit 2; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for ((i = 0; i < runs; ++i)); do
  for which in base new; do
    bin=$base; [[ $which == new ]] && bin=$new
    out=$work/$which-$i
    "$bin" run --dataset "$dataset" --out "$out" --quiet --no-backend "$@" >"$out.log" 2>&1 ||
      { echo "$which run $i failed, see its log:" >&2; cat "$out.log" >&2; exit 1; }
  done
done
python3 - "$work" "$runs" <<'PY'
import json, statistics, sys
work, runs = sys.argv[1], int(sys.argv[2])
keys = ["track", "integrate", "raycast", "track+integrate+raycast", "preprocess", "front-end", "ATE (m)"]
def row(path):
    d = json.load(open(path)); t = d["timing"]; s = t["stages"]
    g = lambda k: s.get(k, {}).get("median_ms", float("nan"))
    tir = t.get("median_ms_track_integrate_raycast", g("track") + g("integrate") + g("raycast"))
    return [g("track"), g("integrate"), g("raycast"), tir, g("preprocess"), t["median_ms_per_frame"],
            d.get("ate", {}).get("rmse", float("nan"))]
rows = {w: [row(f"{work}/{w}-{i}/run.json") for i in range(runs)] for w in ("base", "new")}
print("| build | " + " | ".join(keys) + " |")
print("|---" * (len(keys) + 1) + "|")
med = {}
for w in ("base", "new"):
    cols = list(zip(*rows[w]))
    med[w] = [statistics.median(c) for c in cols]
    print(f"| {w} ({runs} runs, each / median) | " + " | ".join(
        " / ".join(f"{v:.4f}" if k == "ATE (m)" else f"{v:.1f}" for v in c) + f" / **{m:.4g}**"
        for k, c, m in zip(keys, cols, med[w])) + " |")
print("| new / base | " + " | ".join(f"{n / b:.2f}" if b else "-" for n, b in zip(med["new"], med["base"])) + " |")
PY
