// Live sensors (io/live_source.h) without hardware: the "no device found" errors, and the freenect source tracking a
// fakenect replay (libfreenect-bin) of a dump written from a TUM folder. The replay runs this test binary again
// under the `fakenect` wrapper, which points the dynamic linker at fakenect's libfreenect and FAKENECT_PATH at the dump.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <iostream>

#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/live_source.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/pipeline/slam.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace rgbdslam {
namespace {

constexpr int kReplayFrames = 60;

TEST(LiveSource, FreenectWithoutADeviceSaysSo) {
#ifndef RGBDSLAM_HAVE_FREENECT
  GTEST_SKIP() << "built without libfreenect (libfreenect-dev)";
#endif
  if (std::getenv("FAKENECT_PATH")) GTEST_SKIP() << "running under fakenect";
  try {
    auto source = openFreenectSource("freenect://0");
    GTEST_SKIP() << "a Kinect is connected: " << source->name();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("freenect://0: no device found"), std::string::npos) << e.what();
  }
  const std::string e = test::errorOf([] { openFreenectSource("freenect://x"); });
  EXPECT_NE(e.find("freenect://N"), std::string::npos) << e;
}

TEST(LiveSource, Openni2WithoutADeviceSaysSo) {
#ifndef RGBDSLAM_HAVE_OPENNI2
  GTEST_SKIP() << "built without OpenNI2 (libopenni2-dev)";
#endif
  try {
    auto source = openOpenni2Source("openni2://");
    GTEST_SKIP() << "an OpenNI2 device is connected: " << source->name();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("openni2://: no device found"), std::string::npos) << e.what();
  }
}

TEST(LiveSource, StreamingSourceRefusesRandomAccess) {
  // What a live source inherits from FrameSource: no size, no load(i).
  struct Stream final : FrameSource {
    bool randomAccess() const override { return false; }
    std::optional<RgbdFrame> next() override { return std::nullopt; }
    const SensorConfig& sensor() const override { return s; }
    const std::string& sensorSource() const override { return n; }
    const std::optional<Trajectory>& groundTruth() const override { return g; }
    const std::string& name() const override { return n; }
    SensorConfig s;
    std::string n = "live://test";
    std::optional<Trajectory> g;
  } stream;
  EXPECT_FALSE(stream.knownSize());
  EXPECT_NE(test::errorOf([&] { (void)stream.size(); }).find("live://test: a streaming source"), std::string::npos);
  EXPECT_NE(test::errorOf([&] { (void)stream.load(3); }).find("no random access (frame 3"), std::string::npos);
}

/// Child side: runs under fakenect; tracks freenect://0 and checks it against the folder's ground truth.
TEST(FreenectReplay, TracksTheDump) {
  const char* dump = std::getenv("FAKENECT_PATH");
  const char* folder = std::getenv("RGBDSLAM_REPLAY_FOLDER");
  if (!dump || !folder) GTEST_SKIP() << "the replay half of FreenectReplay.TracksAFakenectReplay (runs under fakenect)";
  TumDataset dataset(folder);
  LiveOptions live;
  live.camera = std::string(folder) + "/camera.yaml";  // the dump has no registration data
  auto source = openFreenectSource("freenect://0", live);
  EXPECT_FALSE(source->randomAccess());
  EXPECT_FALSE(source->knownSize());
  Slam slam(source->sensor(), slamOptions(RunOptions{}));
  Trajectory by_folder_stamp;
  while (std::optional<RgbdFrame> frame = source->next()) {
    ASSERT_LT(static_cast<std::size_t>(frame->index), dataset.size());
    const FrameResult r = slam.process(*frame);
    // Live frames carry host-clock stamps; the dump keeps the folder's order, so frame k is the folder's frame k.
    by_folder_stamp.push_back({dataset.entry(static_cast<std::size_t>(frame->index)).rgb_timestamp, r.T_world_cam});
  }
  ASSERT_EQ(by_folder_stamp.size(), static_cast<std::size_t>(kReplayFrames)) << "frames replayed";
  ASSERT_TRUE(dataset.groundTruth());
  const AteResult ate = computeAte(*dataset.groundTruth(), by_folder_stamp);
  std::cout << "freenect://0 under fakenect: " << by_folder_stamp.size() << " frames, ATE rmse " << ate.error.rmse
            << " m\n";
  EXPECT_LE(ate.error.rmse, 0.03);
}

/// Parent side: writes the dump and runs the child under the fakenect wrapper.
TEST(FreenectReplay, TracksAFakenectReplay) {
#ifndef RGBDSLAM_HAVE_FREENECT
  GTEST_SKIP() << "built without libfreenect (libfreenect-dev)";
#endif
  if (std::getenv("FAKENECT_PATH")) GTEST_SKIP() << "running under fakenect";
  if (std::system("command -v fakenect > /dev/null") != 0) GTEST_SKIP() << "fakenect not installed (libfreenect-bin)";
  RGBDSLAM_REQUIRE_DATA(folder, "tum_fr1_rpy_100");
  const fs::path dir = test::tempDir();
  TumFrameSource source(folder);
  ASSERT_EQ(writeFakenectDump(source, (dir / "dump").string(), kReplayFrames), static_cast<std::size_t>(kReplayFrames));
  const std::string cmd = "RGBDSLAM_REPLAY_FOLDER=" + folder + " fakenect " + (dir / "dump").string() +
                          " /proc/" + std::to_string(getpid()) + "/exe --gtest_filter=FreenectReplay.TracksTheDump";
  const int status = std::system(cmd.c_str());
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << cmd;
}

}  // namespace
}  // namespace rgbdslam
