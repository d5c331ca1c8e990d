// rgbdslam_node end to end (scripts/ros_demo.sh): a private roscore on the loopback, the node started by roslaunch,
// `rosbag play` of a bag made by `rgbdslam convert`, the published poses recorded and evaluated.
// Skipped with a reason without the ROS packages or the data.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/io/trajectory.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace rgbdslam {
namespace {

int run(const std::string& command) {
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(RosNode, PublishesPosesOfAConvertedBag) {
#ifndef RGBDSLAM_HAVE_ROSCPP
  GTEST_SKIP() << "rgbdslam_node not built: the ROS development packages were not found (scripts/setup.sh)";
#endif
  if (run("command -v roscore > /dev/null && command -v roslaunch > /dev/null && command -v rosbag > /dev/null") != 0)
    GTEST_SKIP() << "roscore / roslaunch / rosbag not installed (ros-core, python3-rosbag: scripts/setup.sh)";
  RGBDSLAM_REQUIRE_DATA(folder, "tum_fr1_rpy_100");
  const fs::path dir = test::tempDir();
  const std::string bag = (dir / "rpy.bag").string(), out = (dir / "demo").string();
  ASSERT_EQ(run(RGBDSLAM_BIN_DIR "/rgbdslam convert --from " + folder + " --to " + bag + " > /dev/null"), 0);
  // Quarter speed (7.5 Hz) and a queue that holds the whole bag: on a loaded 2-core CI machine (ctest -j2) the
  // node fell behind and dropped bursts of frames (38 of 100 processed once, with fuzzers running alongside), and
  // the gaps left are beyond what tracking should be asked to bridge here. This test is about the node's wiring
  // (sync, worker, topics, tf, services) and its poses; node.log counts dropped frames when the queue is small.
  const std::string cmd = "cd " RGBDSLAM_SOURCE_DIR " && RGBDSLAM_ROS_PACKAGE_PATH=" RGBDSLAM_BIN_DIR
                          "/../ros_package ROS_DEMO_RATE=0.25 ROS_DEMO_QUEUE=128 scripts/ros_demo.sh " + bag + " " + out + " > " + out +
                          ".log 2>&1";
  const int rc = run(cmd);
  std::ifstream log(out + ".log");
  std::cout << log.rdbuf() << "\n";
  ASSERT_EQ(rc, 0) << cmd;
  const Trajectory poses = readTumTrajectory(out + "/trajectory.txt");
  EXPECT_GE(poses.size(), 90u) << "poses published for 100 frames";
  const Trajectory gt = readTumTrajectory(folder + "/groundtruth.txt");
  const AteResult ate = computeAte(gt, poses);
  EXPECT_LE(ate.error.rmse, 0.03);
  std::cout << "rgbdslam_node: " << poses.size() << " poses, ATE rmse " << ate.error.rmse << " m over " << ate.pairs
            << " pairs\n";
  // roscore on the loopback only: the master's port is bound to 127.0.0.1 (ss -ltn, taken while the node ran).
  std::ifstream port_file(out + "/master_port.txt"), listening(out + "/listening.txt");
  std::string port, address;
  port_file >> port;
  int master_sockets = 0;
  while (listening >> address) {
    if (address.size() <= port.size() + 1 || address.compare(address.size() - port.size() - 1, std::string::npos, ":" + port) != 0)
      continue;
    ++master_sockets;
    EXPECT_EQ(address.rfind("127.0.0.1:", 0), 0u) << "the master listens on " << address;
  }
  if (master_sockets == 0) std::cout << "(ss not available: the loopback binding was not checked)\n";
}

}  // namespace
}  // namespace rgbdslam
