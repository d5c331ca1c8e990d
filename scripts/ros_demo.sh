#!/usr/bin/env bash
# scripts/ros_demo.sh BAG OUT: replays a TUM-layout bag into rgbdslam_node through a private roscore on the
# loopback only, records the poses the node publishes (~odom) and writes them to OUT/trajectory.txt (TUM format).
#
# The node is started by roslaunch from ros/launch/rgbdslam.launch, in the ROS package the build makes.
# Environment: RGBDSLAM_ROS_PACKAGE_PATH (default build/ros_package), ROS_DEMO_RATE (rosbag play rate, default 1),
# ROS_DEMO_QUEUE (the node's ~queue_size, default 4), ROS_DEMO_PORT (default: a free port), ROS_DEMO_ARGS (more
# launch arguments, e.g. "config:=my.yaml"). Logs: OUT/roscore.log, OUT/node.log, OUT/play.log.
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 BAG OUT" >&2
  exit 2
fi
BAG=$1
OUT=$2
PACKAGE_PATH=${RGBDSLAM_ROS_PACKAGE_PATH:-build/ros_package}
RATE=${ROS_DEMO_RATE:-1}
QUEUE=${ROS_DEMO_QUEUE:-4}
PY=/usr/bin/python3
[ -f "$BAG" ] || { echo "ros_demo: bag $BAG not found" >&2; exit 2; }
[ -x "$PACKAGE_PATH/rgbdslam/rgbdslam_node" ] || {
  echo "ros_demo: $PACKAGE_PATH/rgbdslam/rgbdslam_node not built (needs the ROS packages, scripts/setup.sh)" >&2
  exit 2
}
PACKAGE_PATH=$(cd "$PACKAGE_PATH" && pwd)
for tool in roscore roslaunch rosbag rostopic rosparam rosservice; do
  command -v $tool > /dev/null || { echo "ros_demo: $tool not found (ros-core, scripts/setup.sh)" >&2; exit 2; }
done
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
PORT=${ROS_DEMO_PORT:-$($PY -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')}

# Loopback only: the master binds 127.0.0.1 when ROS_IP is a loopback address (rosgraph.network), and every node
# advertises 127.0.0.1. ROS_HOME keeps logs and the run id out of ~/.ros.
export ROS_MASTER_URI=http://127.0.0.1:$PORT ROS_IP=127.0.0.1
unset ROS_HOSTNAME
export ROS_HOME=$OUT/ros_home ROS_LOG_DIR=$OUT/ros_home/log
export ROS_PACKAGE_PATH=$PACKAGE_PATH${ROS_PACKAGE_PATH:+:$ROS_PACKAGE_PATH}
mkdir -p "$ROS_LOG_DIR"

pids=()
cleanup() {
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do kill -INT "${pids[$i]}" 2> /dev/null || true; done
  for pid in "${pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$pid" 2> /dev/null || break; sleep 0.1; done
    kill -KILL "$pid" 2> /dev/null || true
  done
}
trap cleanup EXIT

roscore -p "$PORT" > "$OUT/roscore.log" 2>&1 &
pids+=($!)
for _ in $(seq 100); do rosparam get /run_id > /dev/null 2>&1 && break; sleep 0.2; done
rosparam get /run_id > /dev/null 2>&1 || { echo "ros_demo: roscore did not start (see $OUT/roscore.log)" >&2; exit 1; }

# The recorder first, so it sees the first pose.
rostopic echo -p /rgbdslam_node/odom > "$OUT/odom.csv" 2> "$OUT/echo.log" &
echo_pid=$!
pids+=($echo_pid)
# shellcheck disable=SC2086
roslaunch --wait rgbdslam rgbdslam.launch queue_size:="$QUEUE" mesh_path:="$OUT/mesh.ply" ${ROS_DEMO_ARGS:-} \
  > "$OUT/node.log" 2>&1 &
node_pid=$!
pids+=($node_pid)
# Wait until the node subscribes to all three topics and the recorder to the node.
for _ in $(seq 150); do
  subs=$(rostopic info /camera/rgb/camera_info 2> /dev/null | grep -c rgbdslam_node || true)
  rec=$(rostopic info /rgbdslam_node/odom 2> /dev/null | grep -A5 Subscribers | grep -c rostopic || true)
  [ "$subs" -ge 1 ] && [ "$rec" -ge 1 ] && break
  kill -0 $node_pid 2> /dev/null || { echo "ros_demo: roslaunch exited (see $OUT/node.log)" >&2; exit 1; }
  kill -0 $echo_pid 2> /dev/null || { echo "ros_demo: the recorder (rostopic echo) exited: $(tail -1 "$OUT/echo.log")" >&2; exit 1; }
  sleep 0.2
done
[ "$subs" -ge 1 ] && [ "$rec" -ge 1 ] || { echo "ros_demo: the node or the recorder did not subscribe in time" >&2; exit 1; }
echo "$PORT" > "$OUT/master_port.txt"
ss -ltn 2> /dev/null | awk 'NR > 1 {print $4}' > "$OUT/listening.txt" || true

rosbag play --quiet -r "$RATE" "$BAG" > "$OUT/play.log" 2>&1
# Let the worker drain its queue: wait until processed stops growing.
last=-1
for _ in $(seq 120); do
  sleep 1
  now=$(rosparam get /rgbdslam_node/stats/processed 2> /dev/null || echo 0)
  [ "$now" = "$last" ] && break
  last=$now
done
rosservice call /rgbdslam_node/save_mesh > "$OUT/save_mesh.log" 2>&1 || true
sleep 1
cleanup
trap - EXIT

# odom.csv (rostopic echo -p): %time,field.header.seq,field.header.stamp,...,field.pose.pose.position.x, ...
$PY - "$OUT/odom.csv" "$OUT/trajectory.txt" << 'PYEOF'
import csv, sys
rows = list(csv.reader(open(sys.argv[1])))
if not rows:
    sys.exit("ros_demo: the node published no pose")
head = rows[0]
col = {name: i for i, name in enumerate(head)}
keys = ["field.pose.pose.position." + a for a in "xyz"] + ["field.pose.pose.orientation." + a for a in "xyzw"]
with open(sys.argv[2], "w") as out:
    out.write("# rgbdslam_node poses (nav_msgs/Odometry on /rgbdslam_node/odom), recorded by scripts/ros_demo.sh\n")
    for r in rows[1:]:
        stamp = int(r[col["field.header.stamp"]]) * 1e-9
        out.write("%.6f %s\n" % (stamp, " ".join(r[col[k]] for k in keys)))
print("ros_demo: %d poses -> %s" % (len(rows) - 1, sys.argv[2]))
PYEOF
grep -E 'frames received' "$OUT/node.log" | tail -1 || true
