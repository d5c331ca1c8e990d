#!/usr/bin/env bash
# Whole-sequence benchmark: rgbdslam and (when built) the OpenCV and Open3D peers of ../shared/peers on the same
# sequence, in the same script, scored by `rgbdslam eval`. Prints ATE, RPE and median ms/frame per
# method, and each method's median time as a ratio to rgbdslam's.
#   scripts/bench_sequence.sh SEQ_DIR [OUT_DIR] [PEER_BUILD_DIR]
# Build the peers first (optional; each is used when built):
#   cmake -S ../shared/peers -B build-peers -DCMAKE_BUILD_TYPE=Release
#   cmake --build build-peers --target peer_opencv peer_open3d   # Open3D: apt-get install libopen3d-dev
# Camera flags for the peers come from SEQ_DIR/camera.yaml (fx fy cx cy depth_scale).
set -euo pipefail
cd "$(dirname "$0")/.."
seq=${1:?usage: bench_sequence.sh SEQ_DIR [OUT_DIR] [PEER_BUILD_DIR]}
out=${2:-out/bench/$(basename "$seq")}
peers=${3:-build-peers}
bin=build/bin/rgbdslam
[ -x "$bin" ] || { echo "build first: cmake --preset release && cmake --build --preset release" >&2; exit 1; }
mkdir -p "$out"
name=$(basename "$seq")

"$bin" run --dataset "$seq" --out "$out/rgbdslam" --quiet > /dev/null
cp "$out/rgbdslam/trajectory.txt" "$out/${name}__rgbdslam.txt"
ours_ms=$(grep -o '"median_ms_per_frame": [0-9.]*' "$out/rgbdslam/run.json" | head -1 | awk '{print $2}')

declare -A ms
ms[rgbdslam]=$ours_ms
yaml="$seq/camera.yaml"
get() { grep -E "^$1:" "$yaml" | head -1 | awk '{print $2}'; }
# Each peer that is built runs on the same frames; METHODS_CV / METHODS_O3D choose its methods ("" skips it).
for peer in opencv open3d; do
  if [ "$peer" = opencv ]; then methods=${METHODS_CV-cv_icp,cv_rgbdicp,cv_rgbd}; prefix=cv_
  else methods=${METHODS_O3D-o3dt_slam_p2l_nobf}; prefix=o3d; fi
  [ -x "$peers/peer_$peer" ] && [ -n "$methods" ] || continue
  "$peers/peer_$peer" --seq "$seq" --out "$out" --methods "$methods" \
      --fx "$(get fx)" --fy "$(get fy)" --cx "$(get cx)" --cy "$(get cy)" --scale "$(get depth_scale)" \
      > "$out/peers_$peer.log" 2>&1
  for f in "$out"/"$name"__"$prefix"*.timing.txt; do
    [ -e "$f" ] || continue
    m=$(basename "$f" .timing.txt); m=${m#"${name}__"}
    ms[$m]=$(grep -v '^#' "$f" | awk '{print $NF}' | sort -g | awk '{a[NR]=$1} END {print (NR % 2 ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2)}')
  done
done

printf '| method | ATE rmse [m] | RPE trans [m/s] | RPE rot [deg/s] | median ms/frame | time / rgbdslam |\n|---|---|---|---|---|---|\n'
for m in "${!ms[@]}"; do
  "$bin" eval --gt "$seq/groundtruth.txt" --est "$out/${name}__$m.txt" --json "$out/$m.eval.json" > /dev/null
  j="$out/$m.eval.json"
  ate=$(python3 -c "import json;d=json.load(open('$j'));print('%.4f %.4f %.3f'%(d['ate']['rmse'],d['rpe']['trans']['rmse'],d['rpe']['rot_deg']['rmse']))")
  read -r a t r <<< "$ate"
  printf '| %s | %s | %s | %s | %.1f | %.2f |\n' "$m" "$a" "$t" "$r" "${ms[$m]}" "$(awk -v a="${ms[$m]}" -v b="$ours_ms" 'BEGIN {print a / b}')"
done
