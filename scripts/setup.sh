#!/usr/bin/env bash
# Installs every build and test dependency of rgbdslam from Debian 12 packages.
# Idempotent: packages already present are skipped, so re-running is cheap.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config git ccache
  libeigen3-dev libceres-dev libopencv-dev libtbb-dev libnanoflann-dev
  libyaml-cpp-dev libcli11-dev libspdlog-dev libfmt-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev libbenchmark-dev libhwy-dev libdeflate-dev libisal-dev libturbojpeg0-dev
  nodejs chromium
  python3-dev python3-pybind11 pybind11-dev python3-numpy python3-pytest
  clang-16 libclang-rt-16-dev
  # Robot side (issue 14; optional in the build, cmake/Robot.cmake): ROS 1 bags and rgbdslam_node, roscore /
  # roslaunch / rosbag for scripts/ros_demo.sh, python3-rosbag for the independent bag writer in the tests, the Python
  # message classes rostopic and rosservice need (nav_msgs, std_srvs),
  # libfreenect (+ fakenect) and OpenNI2 for live sensors.
  ros-core librosbag-dev libroscpp-dev libmessage-filters-dev libtf2-ros-dev libsensor-msgs-dev libnav-msgs-dev
  libstd-srvs-dev python3-rosbag python3-sensor-msgs python3-nav-msgs python3-std-srvs python3-pil python3-numpy python3-yaml
  libfreenect-dev libfreenect-bin libopenni2-dev iproute2
)
# npm: Debian's package, unless a nodejs that bundles npm (NodeSource's, which conflicts with Debian's npm) is there.
command -v npm >/dev/null 2>&1 || PACKAGES+=(npm)

# three.js for report.html (docs/report.md), from the npm registry at the version pinned in
# third_party/package-lock.json, into third_party/node_modules (git-ignored). Re-run only when the lock changed.
install_node_modules() {
  local dir
  dir="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/third_party"
  if [ -f "$dir/node_modules/.package-lock.json" ] && cmp -s <(sed -n '/"node_modules\/three"/,/}/p' "$dir/package-lock.json") \
       <(sed -n '/"node_modules\/three"/,/}/p' "$dir/node_modules/.package-lock.json"); then
    echo "setup: three.js already installed in $dir/node_modules"
    return
  fi
  echo "setup: npm ci in $dir (three.js for report.html)"
  (cd "$dir" && npm ci --ignore-scripts --no-audit --no-fund --loglevel=error)
}

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PACKAGES[@]} packages already installed"
  install_node_modules
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
# env: sudo drops DEBIAN_FRONTEND; the lock timeout waits for another apt run instead of failing.
$SUDO env DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=600 update -qq
$SUDO env DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=600 install -y -qq --no-install-recommends \
  "${missing[@]}"
install_node_modules
