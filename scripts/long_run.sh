#!/usr/bin/env bash
# The long synthetic run of docs/mapping.md ("Memory budget"): a 5000-frame sequence rendered on the fly
# (nothing written but the outputs) through the default pipeline under a TSDF memory budget, with the whole
# process's peak RSS taken both from run.json (memory.peak_rss_mb) and from /usr/bin/time when available.
#
#   scripts/long_run.sh OUT_DIR BUDGET_MB [extra `rgbdslam run` flags, e.g. --no-backend]
#
# Environment: DATASET (default synthetic:room:handheld), FRAMES (5000), NOISE (kinect), BIN (build/bin/rgbdslam).
# BUDGET_MB 0 = no budget. Not a test: on a quiet 2-core box a 5000-frame run takes of the order of half an hour.
set -euo pipefail
if [[ $# -lt 2 ]]; then
  sed -n '2,9p' "$0"
  exit 2
fi
out=$1
budget=$2
shift 2
bin=${BIN:-build/bin/rgbdslam}
dataset=${DATASET:-synthetic:room:handheld}
frames=${FRAMES:-5000}
noise=${NOISE:-kinect}
mkdir -p "$out"
config="$out/budget.yaml"
printf 'tracker:\n  mapping:\n    memory_budget_mb: %s\n' "$budget" > "$config"
cmd=("$bin" run --dataset "$dataset" --synthetic-frames "$frames" --synthetic-noise "$noise" --config "$config"
     --out "$out" --quiet "$@")
echo "${cmd[*]}" > "$out/command.txt"
if [[ -x /usr/bin/time ]]; then
  /usr/bin/time -v -o "$out/time.txt" "${cmd[@]}" 2>&1 | tee "$out/log.txt"
else
  "${cmd[@]}" 2>&1 | tee "$out/log.txt"
fi
python3 - "$out/run.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
m, mem = r.get("map", {}), r["memory"]
print(f"frames {r['frames']}  ATE {r.get('ate', {}).get('rmse', float('nan')):.4f} m  "
      f"median {r['timing']['median_ms_per_frame']:.1f} ms/frame (render {r['timing']['stages']['io']['median_ms']:.1f} ms)")
print(f"peak RSS {mem['peak_rss_mb']:.1f} MiB (end of frames {mem['peak_rss_mb_frames']:.1f} MiB); "
      f"map RAM peak {m.get('voxel_ram_peak_mb', 0):.1f} MiB, blocks written {m.get('blocks_written_to_disk', 0)}, "
      f"read {m.get('blocks_read_from_disk', 0)}, on disk at the end {m.get('blocks_disk', 0)}")
if "backend" in r:
    b = r["backend"]
    print(f"back-end: {b['submaps']} sub-maps, model {b['map']['model_memory_mb']:.1f} MiB, "
          f"odometry ATE {b.get('odometry_ate', {}).get('rmse', float('nan')):.4f} m")
PY
