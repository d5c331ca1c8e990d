// `rgbdslam run` end to end: outputs and run.json keys, ground-truth evaluation, bad input, skipping bad
// frames, and the configuration (YAML round trip, unknown keys).
#include <gtest/gtest.h>

#include <filesystem>
#include <cstdlib>
#include <fstream>
#include <sys/wait.h>
#include <unistd.h>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/ply.h"
#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/synth/generator.h"
#include "test_util.h"

using namespace rgbdslam;
namespace fs = std::filesystem;

namespace {

nlohmann::json readJson(const fs::path& p) {
  std::ifstream f(p);
  return nlohmann::json::parse(f);
}

// A small synthetic sequence on disk, written once per process. ctest runs every test in its own process,
// in parallel, so the folder is unique to the process.
const std::string& smallSequence() {
  static const std::string dir = [] {
    const fs::path d = test::processTempRoot() / "pipeline_sequence";
    fs::remove_all(d);
    synth::SynthOptions so;
    so.frames = 40;  // > 1 s, so the RPE over 1 s has pairs
    synth::writeSequence(so, d.string());
    return d.string();
  }();
  return dir;
}

}  // namespace

TEST(Pipeline, WritesTrajectoryAndRunJsonWithMetrics) {
  const fs::path out = test::tempDir();
  RunOptions o;
  o.dataset = smallSequence();
  o.out = out.string();
  o.quiet = true;
  const RunSummary s = runOdometry(o);
  EXPECT_EQ(s.frames, 40u);
  const Trajectory traj = readTumTrajectory((out / "trajectory.txt").string());
  ASSERT_EQ(traj.size(), 40u);
  const nlohmann::json j = readJson(out / "run.json");
  EXPECT_EQ(j.at("status"), "completed");
  EXPECT_EQ(j.at("frames"), 40);
  EXPECT_EQ(j.at("tracker"), "tsdf");
  EXPECT_GT(j.at("timing").at("median_ms_per_frame").get<double>(), 0.0);
  for (const char* stage : {"io", "preprocess", "track", "integrate", "raycast"})
    EXPECT_TRUE(j.at("timing").at("stages").at(stage).contains("median_ms")) << stage;
  // The back-end's fusion into its sub-map runs on the frame's thread: it is a stage of the frame, and the frame's
  // time covers it.
  ASSERT_TRUE(j.at("timing").at("stages").contains("submap_fusion"));
  const auto& per_frame = j.at("timing").at("per_frame");
  for (std::size_t k = 0; k < per_frame.at("frame").size(); ++k)
    EXPECT_GE(per_frame.at("frame")[k].get<double>(), per_frame.at("submap_fusion")[k].get<double>()) << k;
  // The median of each frame's track + integrate + raycast is at least the median of any one of them.
  const double tir = j.at("timing").at("median_ms_track_integrate_raycast").get<double>();
  for (const char* stage : {"track", "integrate", "raycast"})
    EXPECT_GE(tir, j.at("timing").at("stages").at(stage).at("median_ms").get<double>()) << stage;
  EXPECT_LT(j.at("ate").at("rmse").get<double>(), 0.01);
  EXPECT_TRUE(j.at("rpe").at("trans").contains("rmse"));
  EXPECT_TRUE(j.at("rpe").at("rot_deg").contains("rmse"));
  EXPECT_TRUE(fs::exists(out / "trajectory.svg"));
  EXPECT_TRUE(fs::exists(out / "errors.svg"));
  EXPECT_EQ(j.at("config").at("tracker").at("name"), "tsdf");
  // The TSDF map's outputs.
  EXPECT_GT(readPlyMesh((out / "mesh.ply").string()).triangles.size(), 1000u);
  EXPECT_TRUE(fs::exists(out / "view_0.png"));
  EXPECT_GT(j.at("map").at("integrated_frames").get<int>(), 30);
}

TEST(Pipeline, MaxFramesLimitsTheRun) {
  const fs::path out = test::tempDir();
  RunOptions o;
  o.dataset = smallSequence();
  o.out = out.string();
  o.quiet = true;
  o.max_frames = 5;
  EXPECT_EQ(runOdometry(o).frames, 5u);
}

TEST(Pipeline, MissingDatasetNamesTheFolder) {
  RunOptions o;
  o.dataset = "/nonexistent/sequence_xyz";
  o.out = test::tempDir().string();
  try {
    runOdometry(o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("sequence_xyz"), std::string::npos) << e.what();
  }
}

TEST(Pipeline, CorruptFrameFailsOrIsSkipped) {
  const fs::path seq = test::tempDir("_seq");
  fs::copy(smallSequence(), seq, fs::copy_options::recursive | fs::copy_options::overwrite_existing);
  // Corrupt the 4th depth image.
  std::vector<fs::path> depths;
  for (const auto& e : fs::directory_iterator(seq / "depth")) depths.push_back(e.path());
  std::sort(depths.begin(), depths.end());
  { std::ofstream(depths[3], std::ios::trunc) << "not a png"; }
  const fs::path out = test::tempDir("_out");
  RunOptions o;
  o.dataset = seq.string();
  o.out = out.string();
  o.quiet = true;
  try {
    runOdometry(o);
    FAIL() << "a corrupt frame must stop the run without --skip-bad-frames";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(depths[3].filename().string()), std::string::npos) << e.what();
  }
  // The poses before the bad frame are kept, and run.json says what happened.
  EXPECT_EQ(readTumTrajectory((out / "trajectory.txt").string()).size(), 3u);
  EXPECT_EQ(readJson(out / "run.json").at("status"), "failed");

  o.skip_bad_frames = true;
  const RunSummary s = runOdometry(o);
  EXPECT_EQ(s.frames, 39u);
  EXPECT_EQ(s.skipped, 1u);
  EXPECT_EQ(readJson(out / "run.json").at("frames_skipped").size(), 1u);
}

TEST(Pipeline, SyntheticDatasetSpec) {
  const fs::path out = test::tempDir();
  RunOptions o;
  o.dataset = "synthetic:poster:handheld";
  o.synthetic_frames = 4;
  o.synthetic_noise = "none";
  o.out = out.string();
  o.quiet = true;
  EXPECT_EQ(runOdometry(o).frames, 4u);
  EXPECT_EQ(readJson(out / "run.json").at("synthetic").at("scene"), "poster");
  o.dataset = "synthetic:nope";
  EXPECT_THROW(runOdometry(o), Error);
}

TEST(Config, YamlOverridesDefaultsAndRoundTrips) {
  RunOptions o;
  applyYamlConfig("max_frames: 7\ntracker:\n  icp:\n    iterations: [3, 2, 1]\n    max_distance: 0.05\n", "test.yaml", o);
  EXPECT_EQ(o.max_frames, 7);
  EXPECT_EQ(o.tracker.icp.iterations, (std::vector<int>{3, 2, 1}));
  EXPECT_FLOAT_EQ(o.tracker.icp.max_distance, 0.05f);
  EXPECT_EQ(o.tracker.pyramid.levels, 3);  // untouched keys keep their defaults
  RunOptions back;
  applyYamlConfig(configToYaml(o), "printed", back);
  EXPECT_EQ(configToJson(back), configToJson(o));
  EXPECT_EQ(back.tracker.icp.huber_delta, o.tracker.icp.huber_delta);  // the float itself, bit for bit
  // Printed as typed: float options show their shortest spelling, not the widened double's 17 digits.
  const std::string yaml = configToYaml(o);
  EXPECT_NE(yaml.find("huber_delta: 0.01\n"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("max_distance: 0.05\n"), std::string::npos) << yaml;
}

TEST(Config, UnknownKeysAndBadValuesAreErrors) {
  RunOptions o;
  try {
    applyYamlConfig("tracker:\n  icp:\n    max_distnce: 0.1\n", "my.yaml", o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("tracker.icp.max_distnce"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("my.yaml"), std::string::npos);
  }
  EXPECT_THROW(applyYamlConfig("max_frames: lots\n", "my.yaml", o), Error);
  EXPECT_THROW(applyYamlConfig("tracker:\n  motion_model: psychic\n", "my.yaml", o), Error);
  EXPECT_THROW(applyYamlConfig("[1, 2]\n", "my.yaml", o), Error);
  EXPECT_THROW(applyYamlConfig("tracker: {pyramid: {levels: 4}}\n", "my.yaml", o), Error);  // 3 iteration counts
}

TEST(RunCommand, BadInputExitsNonZeroNamingTheFile) {
  const fs::path binary = fs::path(RGBDSLAM_BIN_DIR) / "rgbdslam";
  if (!fs::exists(binary)) GTEST_SKIP() << "rgbdslam binary not built at " << binary;
  const fs::path dir = test::tempDir();
  const std::string log = (dir / "log.txt").string();
  auto run = [&](const std::string& args) {
    const int status = std::system((binary.string() + " run --quiet " + args + " > " + log + " 2>&1").c_str());
    std::ifstream f(log);
    return std::make_pair(WEXITSTATUS(status), std::string(std::istreambuf_iterator<char>(f), {}));
  };
  auto [code, text] = run("--dataset /nonexistent/folder_abc --out " + (dir / "o").string());
  EXPECT_EQ(code, 2);
  EXPECT_NE(text.find("folder_abc"), std::string::npos) << text;
  { std::ofstream(dir / "bad.yaml") << "tracker:\n  nmae: x\n"; }
  std::tie(code, text) = run("--config " + (dir / "bad.yaml").string());
  EXPECT_EQ(code, 2);
  EXPECT_NE(text.find("tracker.nmae"), std::string::npos) << text;
  std::tie(code, text) = run("--print-config --max-frames 3");
  EXPECT_EQ(code, 0);
  EXPECT_NE(text.find("max_frames: 3"), std::string::npos) << text;
}
