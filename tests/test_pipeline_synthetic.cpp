// `rgbdslam run --dataset synthetic:...`: frames rendered on the fly give the run that the sequence written to
// OUT/dataset and read back gives (synthetic_write), without writing any image.
#include <gtest/gtest.h>
#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/pipeline/run_reporter.h"
#include "test_util.h"

namespace rgbdslam {
namespace {

namespace fs = std::filesystem;

nlohmann::json readJson(const fs::path& path) {
  std::ifstream f(path);
  return nlohmann::json::parse(f);
}

RunOptions shortRun(const fs::path& out, bool write) {
  RunOptions o;
  o.dataset = "synthetic:room:handheld";
  o.synthetic_frames = 6;
  o.synthetic_noise = "kinect";
  o.synthetic_write = write;
  o.backend.enabled = false;
  o.out = out.string();
  o.quiet = true;
  return o;
}

TEST(PipelineSynthetic, OnTheFlyEqualsTheWrittenSequence) {
  const fs::path base = test::tempDir();
  const RunSummary memory = runOdometry(shortRun(base / "memory", false));
  EXPECT_FALSE(fs::exists(base / "memory" / "dataset"));  // nothing written
  const RunSummary disk = runOdometry(shortRun(base / "disk", true));
  EXPECT_TRUE(fs::is_regular_file(base / "disk" / "dataset" / "associations.txt"));

  ASSERT_EQ(memory.frames, 6u);
  ASSERT_EQ(disk.frames, 6u);
  EXPECT_EQ(memory.tracking_failures, 0u);
  for (std::size_t k = 0; k < memory.trajectory.size(); ++k) {
    EXPECT_EQ(memory.trajectory[k].timestamp, disk.trajectory[k].timestamp);
    EXPECT_TRUE(memory.trajectory[k].T_world_cam.isApprox(disk.trajectory[k].T_world_cam, 1e-9)) << k;
  }
  ASSERT_TRUE(memory.ate_rmse && disk.ate_rmse);
  EXPECT_NEAR(*memory.ate_rmse, *disk.ate_rmse, 1e-7);
  EXPECT_LT(*memory.ate_rmse, 0.01);  // the room tracks to millimetres over 6 frames

  const nlohmann::json report = readJson(base / "memory" / "run.json");
  EXPECT_EQ(report.at("dataset").at("folder"), "synthetic:room:handheld");
  EXPECT_EQ(report.at("dataset").at("camera_source"), "synthetic generator");
  EXPECT_EQ(report.at("synthetic").at("written"), false);
  EXPECT_EQ(readJson(base / "disk" / "run.json").at("synthetic").at("written"), true);
  // Rendered in memory, the exact ground truth is written next to the trajectory (the disk run has its own).
  EXPECT_TRUE(fs::is_regular_file(base / "memory" / "groundtruth.txt"));
  EXPECT_EQ(report.at("outputs").at("groundtruth"), (base / "memory" / "groundtruth.txt").string());
  EXPECT_EQ(readTumTrajectory((base / "memory" / "groundtruth.txt").string()).size(), 6u);

  // The heap faulted in before the first frame: 256 bytes per pixel of the camera, by default.
  const nlohmann::json& camera = report.at("dataset").at("camera");
  EXPECT_NEAR(report.at("memory_prefault").at("mb").get<double>(),
              256.0 * camera.at("width").get<double>() * camera.at("height").get<double>() / 1048576.0, 1e-9);
  // How long the loop waited for decoded frames: part of its wall time.
  const nlohmann::json& timing = report.at("timing");
  EXPECT_GE(timing.at("reader_wait_s").get<double>(), 0.0);
  EXPECT_LE(timing.at("reader_wait_s").get<double>(), timing.at("wall_s").get<double>());
  // ... and where: per processed frame, summing to at most the whole (the wait for the end of the list is not a
  // frame's).
  double waited_ms = 0.0;
  for (const auto& ms : timing.at("per_frame").at("reader_wait")) waited_ms += ms.get<double>();
  EXPECT_EQ(timing.at("per_frame").at("reader_wait").size(), 6u);
  EXPECT_LE(waited_ms, timing.at("reader_wait_s").get<double>() * 1000.0 + 0.01);
  // The memory report: whole-process peak RSS at the end and after the frames, and a final sample.
  const nlohmann::json& mem = report.at("memory");
  EXPECT_GT(mem.at("peak_rss_mb_frames").get<double>(), 0.0);
  EXPECT_GE(mem.at("peak_rss_mb").get<double>(), mem.at("peak_rss_mb_frames").get<double>());
  ASSERT_EQ(mem.at("samples").size(), 1u);  // every 250 frames and at the last one
  EXPECT_EQ(mem.at("samples")[0].at("frame"), 6);
  EXPECT_GT(mem.at("samples")[0].at("map_ram_mb").get<double>(), 0.0);
  EXPECT_NEAR(mem.at("samples")[0].at("map_ram_mb").get<double>(), report.at("map").at("voxel_ram_mb").get<double>(),
              1e-9);
}

TEST(PipelineSynthetic, ReadAheadIsBoundedByTheDecodedBytes) {
  // 32 MiB of decoded frames (7 B/px), at least 4 and at most 8 of them.
  EXPECT_EQ(readAheadFrames(640, 480), 8u);
  EXPECT_EQ(readAheadFrames(1280, 720), 5u);
  EXPECT_EQ(readAheadFrames(1920, 1080), 4u);
  EXPECT_EQ(readAheadFrames(160, 120), 8u);
  EXPECT_EQ(readAheadFrames(0, 0), 8u);
}

TEST(PipelineSynthetic, PrefaultedHeapStaysResidentAndIsReused) {
#if defined(__GLIBC__)
  // The frame loop's first frames must find their pages resident (issue 13): after the call, and after its own
  // free, the process holds the bytes (not unmapped, not trimmed), and a second call reuses them.
  constexpr std::size_t kBytes = std::size_t(64) << 20;
  malloc_trim(0);  // what earlier tests of this process freed would be reused, not faulted in
  const double before = rssMb();
  prefaultFrameHeap(kBytes);
  const double after = rssMb();
  EXPECT_GT(after - before, 0.9 * 64.0) << "before " << before << " MB, after " << after << " MB";
  prefaultFrameHeap(kBytes);
  EXPECT_LT(rssMb() - after, 16.0);
#else
  GTEST_SKIP() << "the heap pre-fault is glibc-only";
#endif
}

TEST(PipelineSynthetic, WriteKeyInTheConfiguration) {
  RunOptions o;
  EXPECT_FALSE(o.synthetic_write);
  applyYamlConfig("synthetic:\n  write: true\n", "test.yaml", o);
  EXPECT_TRUE(o.synthetic_write);
  EXPECT_NE(configToYaml(o).find("write: true"), std::string::npos);
}

}  // namespace
}  // namespace rgbdslam
