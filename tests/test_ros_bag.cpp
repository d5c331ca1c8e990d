// ROS 1 bags as datasets (io/bag_source.h) and `rgbdslam convert`: exact round trips, the errors, an independent
// writer (Debian's python3-rosbag) against the folder it came from. Skipped with a reason without the ROS packages.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>

#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/frame_source.h"
#include "rgbdslam/io/image_io.h"
#include "rgbdslam/io/trajectory.h"
#include "test_util.h"
#ifdef RGBDSLAM_HAVE_ROSBAG
#include "../src/io/ros_bag_raw.h"
#include "rgbdslam/io/bag_source.h"
#endif

namespace fs = std::filesystem;
using rgbdslam::test::errorOf;
using rgbdslam::test::tempDir;

namespace rgbdslam {
namespace {

#ifndef RGBDSLAM_HAVE_ROSBAG
#define REQUIRE_ROSBAG() GTEST_SKIP() << "built without ROS bag support (librosbag-dev, libsensor-msgs-dev)"
#else
#define REQUIRE_ROSBAG() (void)0

SensorConfig smallSensor() {
  SensorConfig s;
  s.name = "small";
  s.camera.width = 32;
  s.camera.height = 24;
  s.camera.fx = 30.5;
  s.camera.fy = 31.25;
  s.camera.cx = 15.5;
  s.camera.cy = 11.75;
  s.camera.distortion = {0.25, -0.5, 0.001, -0.002, 0.75};
  return s;
}

std::vector<RgbdFrame> randomFrames(int n, const SensorConfig& s) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> depth(0.3f, 6.0f);
  std::uniform_int_distribution<int> byte(0, 255), hole(0, 9);
  std::vector<RgbdFrame> frames;
  for (int k = 0; k < n; ++k) {
    RgbdFrame f;
    f.index = k;
    f.timestamp = 1305031229.528748 + k / 30.0;
    f.depth = DepthImage(s.camera.width, s.camera.height);
    f.colour = ColourImage(s.camera.width, s.camera.height);
    for (int i = 0; i < s.camera.width * s.camera.height; ++i) {
      f.depth.data()[i] = hole(rng) == 0 ? 0.0f : depth(rng);
      f.colour.data()[i] = Rgb8{static_cast<std::uint8_t>(byte(rng)), static_cast<std::uint8_t>(byte(rng)),
                                static_cast<std::uint8_t>(byte(rng))};
    }
    frames.push_back(std::move(f));
  }
  return frames;
}

void writeBag(const std::string& path, const std::vector<RgbdFrame>& frames, const SensorConfig& s,
              bool depth_mm = false, const BagOptions& options = {}) {
  BagWriter writer(path, s, options, depth_mm);
  for (const auto& f : frames) writer.write(f, f.timestamp + 0.004);
  writer.close();
}
#endif

int run(const std::string& command) {
  const int status = std::system((command + " > /dev/null 2>&1").c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

const std::string kBin = RGBDSLAM_BIN_DIR "/rgbdslam";

TEST(BagSource, WrittenFramesReadBackExactly32FC1) {
  REQUIRE_ROSBAG();
#ifdef RGBDSLAM_HAVE_ROSBAG
  const SensorConfig s = smallSensor();
  const auto frames = randomFrames(6, s);
  const std::string bag = (tempDir() / "x.bag").string();
  writeBag(bag, frames, s);
  BagFrameSource source(bag);
  ASSERT_EQ(source.size(), frames.size());
  ASSERT_TRUE(source.randomAccess());
  EXPECT_EQ(source.knownSize(), frames.size());
  EXPECT_EQ(source.depthEncoding(), "32FC1");
  const PinholeCamera& c = source.sensor().camera;
  EXPECT_EQ(c.width, 32);
  EXPECT_EQ(c.height, 24);
  EXPECT_DOUBLE_EQ(c.fx, 30.5);
  EXPECT_DOUBLE_EQ(c.fy, 31.25);
  EXPECT_DOUBLE_EQ(c.cx, 15.5);
  EXPECT_DOUBLE_EQ(c.cy, 11.75);
  EXPECT_DOUBLE_EQ(c.distortion.k1, 0.25);
  EXPECT_DOUBLE_EQ(c.distortion.p2, -0.002);
  EXPECT_DOUBLE_EQ(c.distortion.k3, 0.75);
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const std::optional<RgbdFrame> f = source.next();  // streaming and random access agree
    ASSERT_TRUE(f);
    const RgbdFrame g = source.load(k);
    EXPECT_EQ(f->index, static_cast<int>(k));
    EXPECT_NEAR(f->timestamp, frames[k].timestamp, 1e-6);
    EXPECT_NEAR(source.stamps(k).second, frames[k].timestamp + 0.004, 1e-6);
    for (int i = 0; i < 32 * 24; ++i) {
      ASSERT_EQ(f->depth.data()[i], frames[k].depth.data()[i]) << "frame " << k << " pixel " << i;
      ASSERT_EQ(g.depth.data()[i], frames[k].depth.data()[i]);
      ASSERT_EQ(f->colour.data()[i], frames[k].colour.data()[i]);
    }
  }
  EXPECT_FALSE(source.next());
#endif
}

TEST(BagSource, MillimetreDepthWithinHalfAMillimetre) {
  REQUIRE_ROSBAG();
#ifdef RGBDSLAM_HAVE_ROSBAG
  const SensorConfig s = smallSensor();
  const auto frames = randomFrames(3, s);
  const std::string bag = (tempDir() / "mm.bag").string();
  writeBag(bag, frames, s, /*depth_mm=*/true);
  BagFrameSource source(bag);
  EXPECT_EQ(source.depthEncoding(), "16UC1");
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const RgbdFrame f = source.load(k);
    for (int i = 0; i < 32 * 24; ++i) {
      const float truth = frames[k].depth.data()[i];
      if (truth == 0.0f) ASSERT_EQ(f.depth.data()[i], 0.0f);
      else ASSERT_NEAR(f.depth.data()[i], truth, 0.0005 + 1e-6);
    }
  }
#endif
}

TEST(BagSource, BgrColourAndNanDepthFromAnotherWriter) {
  REQUIRE_ROSBAG();
#ifdef RGBDSLAM_HAVE_ROSBAG
  // Written through the raw layer as other tools write it: bgr8, NaN for no depth, big-endian depth words.
  const std::string bag = (tempDir() / "bgr.bag").string();
  {
    rosraw::BagWriter w(bag);
    rosraw::CameraInfo info;
    info.width = 2;
    info.height = 1;
    info.K = {100, 0, 1, 0, 100, 0.5, 0, 0, 1};
    rosraw::Image rgb;
    rgb.stamp = 10.0;
    rgb.width = 2, rgb.height = 1, rgb.step = 8;  // padded rows
    rgb.encoding = "bgr8";
    rgb.data = {1, 2, 3, 4, 5, 6, 0, 0};
    rosraw::Image depth;
    depth.stamp = 10.01;
    depth.width = 2, depth.height = 1, depth.step = 8;
    depth.encoding = "32FC1";
    depth.bigendian = true;
    const float nan = std::numeric_limits<float>::quiet_NaN(), d = 1.5f;
    std::uint8_t b[4];
    std::memcpy(b, &nan, 4);
    depth.data = {b[3], b[2], b[1], b[0]};
    std::memcpy(b, &d, 4);
    depth.data.insert(depth.data.end(), {b[3], b[2], b[1], b[0]});
    w.write("/camera/rgb/image_color", rgb, 0);
    info.stamp = 10.0;
    w.write("/camera/rgb/camera_info", info, 0);
    w.write("/camera/depth/image", depth, 0);
    w.close();
  }
  BagFrameSource source(bag);
  const RgbdFrame f = source.load(0);
  EXPECT_EQ(f.colour(0, 0), (Rgb8{3, 2, 1}));
  EXPECT_EQ(f.colour(1, 0), (Rgb8{6, 5, 4}));
  EXPECT_EQ(f.depth(0, 0), 0.0f);  // NaN = no measurement
  EXPECT_EQ(f.depth(1, 0), 1.5f);
#endif
}

TEST(BagSource, ErrorsNameTheTopicAndWhatWasFound) {
  REQUIRE_ROSBAG();
#ifdef RGBDSLAM_HAVE_ROSBAG
  const SensorConfig s = smallSensor();
  const auto frames = randomFrames(2, s);
  const fs::path dir = tempDir();
  const std::string bag = (dir / "x.bag").string();
  writeBag(bag, frames, s);

  BagOptions missing;
  missing.depth_topic = "/camera/depth_registered/image_raw";
  std::string e = errorOf([&] { BagFrameSource source(bag, missing); });
  EXPECT_NE(e.find("/camera/depth_registered/image_raw"), std::string::npos) << e;
  EXPECT_NE(e.find("/camera/depth/image (sensor_msgs/Image)"), std::string::npos) << e;  // what was found
  EXPECT_NE(e.find("--depth-topic"), std::string::npos) << e;

  BagOptions wrong_type;
  wrong_type.rgb_topic = "/camera/rgb/camera_info";
  e = errorOf([&] { BagFrameSource source(bag, wrong_type); });
  EXPECT_NE(e.find("is sensor_msgs/CameraInfo, expected sensor_msgs/Image"), std::string::npos) << e;

  BagOptions no_info;
  no_info.camera_info_topic = "/elsewhere/camera_info";
  e = errorOf([&] { BagFrameSource source(bag, no_info); });
  EXPECT_NE(e.find("no camera_info"), std::string::npos) << e;
  EXPECT_NE(e.find("/elsewhere/camera_info"), std::string::npos) << e;
  EXPECT_NE(e.find("--camera"), std::string::npos) << e;

  // Another encoding: mono8 colour.
  const std::string mono = (dir / "mono.bag").string();
  {
    rosraw::BagWriter w(mono);
    rosraw::CameraInfo info;
    info.width = 1, info.height = 1, info.stamp = 1.0;
    info.K = {100, 0, 0, 0, 100, 0, 0, 0, 1};
    rosraw::Image rgb;
    rgb.width = rgb.height = 1, rgb.step = 1, rgb.encoding = "mono8", rgb.data = {7}, rgb.stamp = 1.0;
    rosraw::Image depth;
    depth.width = depth.height = 1, depth.step = 4, depth.encoding = "32FC1", depth.data = {0, 0, 0x80, 0x3f}, depth.stamp = 1.0;
    w.write("/camera/rgb/image_color", rgb, 0);
    w.write("/camera/rgb/camera_info", info, 0);
    w.write("/camera/depth/image", depth, 0);
  }
  e = errorOf([&] { BagFrameSource source(mono); });
  EXPECT_NE(e.find("/camera/rgb/image_color has encoding 'mono8', expected rgb8 or bgr8"), std::string::npos) << e;

  e = errorOf([&] { BagFrameSource source((dir / "absent.bag").string()); });
  EXPECT_NE(e.find("absent.bag not found"), std::string::npos) << e;
  std::ofstream(dir / "junk.bag") << "not a bag";
  e = errorOf([&] { BagFrameSource source((dir / "junk.bag").string()); });
  EXPECT_NE(e.find("junk.bag: cannot open"), std::string::npos) << e;
#endif
}

TEST(Convert, FolderToBagToFolderIsLossless) {
  REQUIRE_ROSBAG();
  RGBDSLAM_REQUIRE_DATA(folder, "tum_fr1_rpy_100");
  const fs::path dir = tempDir();
  const std::string bag = (dir / "rpy.bag").string(), back = (dir / "back").string();
  ASSERT_EQ(run(kBin + " convert --from " + folder + " --to " + bag + " --max-frames 8"), 0);
  ASSERT_EQ(run(kBin + " convert --from " + bag + " --to " + back), 0);
  TumDataset a(folder), b(back);
  ASSERT_EQ(b.size(), 8u);
  EXPECT_EQ(b.sensor().camera.fx, a.sensor().camera.fx);
  EXPECT_EQ(b.sensor().camera.distortion.k3, a.sensor().camera.distortion.k3);
  for (std::size_t i = 0; i < b.size(); ++i) {
    EXPECT_NEAR(b.entry(i).rgb_timestamp, a.entry(i).rgb_timestamp, 1e-6);
    EXPECT_NEAR(b.entry(i).depth_timestamp, a.entry(i).depth_timestamp, 1e-6);
    const RgbdFrame fa = a.load(i), fb = b.load(i);
    for (int p = 0; p < fa.depth.width() * fa.depth.height(); ++p) {
      ASSERT_EQ(fa.depth.data()[p], fb.depth.data()[p]) << "frame " << i << " pixel " << p;
      ASSERT_EQ(fa.colour.data()[p], fb.colour.data()[p]);
    }
  }
}

/// The trajectory `rgbdslam run` writes for a dataset spec.
Trajectory track(const std::string& dataset, const fs::path& out, const std::string& extra = "") {
  const std::string cmd = kBin + " run --dataset " + dataset + " --out " + out.string() +
                          " --no-backend --sync --quiet " + extra;
  EXPECT_EQ(run(cmd), 0) << cmd;
  return readTumTrajectory((out / "trajectory.txt").string());
}

TEST(BagSource, IndependentlyWrittenBagGivesTheFolderTrajectory) {
  REQUIRE_ROSBAG();
  RGBDSLAM_REQUIRE_DATA(folder, "tum_fr1_rpy_100");
  if (run("/usr/bin/python3 -c 'import rosbag, sensor_msgs.msg, PIL, numpy, yaml'") != 0)
    GTEST_SKIP() << "/usr/bin/python3 lacks rosbag, sensor_msgs, PIL or numpy (python3-rosbag, "
                    "python3-sensor-msgs, python3-pil, python3-numpy: scripts/setup.sh)";
  const fs::path dir = tempDir();
  const std::string bag = (dir / "python.bag").string();
  const int frames = 40;
  ASSERT_EQ(run("/usr/bin/python3 " RGBDSLAM_SOURCE_DIR "/tests/tools/write_tum_bag.py " + folder + " " + bag + " " +
                std::to_string(frames)), 0);
  const Trajectory from_folder = track(folder, dir / "folder", "--max-frames " + std::to_string(frames));
  const Trajectory from_bag = track(bag, dir / "bag", "--groundtruth " + folder + "/groundtruth.txt");
  ASSERT_EQ(from_folder.size(), static_cast<std::size_t>(frames));
  ASSERT_EQ(from_bag.size(), from_folder.size());
  const AteResult same = computeAte(from_folder, from_bag);
  EXPECT_EQ(same.pairs, from_folder.size());
  EXPECT_LE(same.error.rmse, 0.002) << "bag vs folder trajectory";
  const Trajectory gt = readTumTrajectory(folder + "/groundtruth.txt");
  const double ate_folder = computeAte(gt, from_folder).error.rmse, ate_bag = computeAte(gt, from_bag).error.rmse;
  EXPECT_NEAR(ate_bag, ate_folder, 0.002);
  std::cout << "python-written bag: ATE vs folder run " << same.error.rmse << " m; vs ground truth: folder "
            << ate_folder << " m, bag " << ate_bag << " m\n";
}

}  // namespace
}  // namespace rgbdslam
