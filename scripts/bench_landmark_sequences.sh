#!/usr/bin/env bash
# The seed-000 landmark tracker on whole real sequences, side by side with the OpenCV odometry peers
# (../shared/peers) in the same script: `rgbdslam run --tracker T --no-backend` for each tracker, the peers'
# ICPOdometry / RgbdICPOdometry / RgbdOdometry on the same frames, all scored by `rgbdslam eval` (ATE rmse,
# RPE over 1 s) with the median ms per frame (rgbdslam: timing.median_ms_per_frame; peers: their timing files,
# image I/O excluded in both).
#   scripts/bench_landmark_sequences.sh SEQ_DIR [OUT_DIR] [PEER_BUILD_DIR]
# Trackers: TRACKERS="icp-photogeo-rbc-approx icp-p2l-rbc-approx" (default). Peers: METHODS_CV (default
# cv_icp,cv_rgbdicp,cv_rgbd); skipped when PEER_BUILD_DIR/peer_opencv is missing. Build the peers with
#   cmake -S ../shared/peers -B build-peers -DCMAKE_BUILD_TYPE=Release && cmake --build build-peers --target peer_opencv
set -euo pipefail
cd "$(dirname "$0")/.."
seq=${1:?usage: bench_landmark_sequences.sh SEQ_DIR [OUT_DIR] [PEER_BUILD_DIR]}
out=${2:-out/bench_landmark/$(basename "$seq")}
peers=${3:-build-peers}
bin=build/bin/rgbdslam
[ -x "$bin" ] || { echo "build first: cmake --preset release && cmake --build --preset release" >&2; exit 1; }
mkdir -p "$out"
name=$(basename "$seq")
median() { grep -v '^#' "$1" | awk '{print $NF}' | sort -g | awk '{a[NR]=$1} END {print (NR % 2 ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2)}'; }

declare -A ms
for t in ${TRACKERS:-icp-photogeo-rbc-approx icp-p2l-rbc-approx}; do
  "$bin" run --dataset "$seq" --out "$out/$t" --tracker "$t" --no-backend --quiet > /dev/null
  cp "$out/$t/trajectory.txt" "$out/${name}__$t.txt"
  ms[$t]=$(python3 -c "import json;print(json.load(open('$out/$t/run.json'))['timing']['median_ms_per_frame'])")
done
if [ -x "$peers/peer_opencv" ]; then
  yaml="$seq/camera.yaml"
  get() { grep -E "^$1:" "$yaml" | head -1 | awk '{print $2}'; }
  "$peers/peer_opencv" --seq "$seq" --out "$out" --methods "${METHODS_CV:-cv_icp,cv_rgbdicp,cv_rgbd}" \
      --fx "$(get fx)" --fy "$(get fy)" --cx "$(get cx)" --cy "$(get cy)" --scale "$(get depth_scale)" > "$out/peers.log" 2>&1
  for f in "$out"/"$name"__cv_*.timing.txt; do
    m=$(basename "$f" .timing.txt); m=${m#"${name}__"}
    ms[$m]=$(median "$f")
  done
fi

printf '| method | ATE rmse [m] | RPE trans [m/s] | RPE rot [deg/s] | median ms/frame |\n|---|---|---|---|---|\n'
for m in "${!ms[@]}"; do
  "$bin" eval --gt "$seq/groundtruth.txt" --est "$out/${name}__$m.txt" --json "$out/$m.eval.json" > /dev/null
  j="$out/$m.eval.json"
  python3 -c "import json;d=json.load(open('$j'));print('| $m | %.4f | %.4f | %.3f | %.1f |'%(d['ate']['rmse'],d['rpe']['trans']['rmse'],d['rpe']['rot_deg']['rmse'],float('${ms[$m]}')))"
done
lscpu | grep 'Model name' || true
