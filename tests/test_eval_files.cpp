// evaluateFiles (what `rgbdslam eval` runs): JSON keys, plot files, report, bad input; and the binary
// itself when it has been built.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"
#include "rgbdslam/eval/evaluate.h"
#include "test_util.h"

namespace rgbdslam {
namespace {

namespace fs = std::filesystem;

std::string readText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Ground truth and a noisy estimate of it, written as TUM files.
void writePair(const fs::path& dir, double est_offset = 0.0) {
  Trajectory gt, est;
  for (int i = 0; i < 120; ++i) {
    const double t = 100.0 + 0.05 * i;
    Vector6d xi;
    xi << std::cos(0.5 * t), std::sin(0.5 * t), 0.1 * std::sin(t), 0.1 * std::sin(t), 0.05, 0.3 * t;
    gt.push_back({t, se3::exp(xi)});
    Vector6d noise;
    noise << 0.01 * std::sin(7.0 * i), 0.01 * std::cos(5.0 * i), 0.005 * std::sin(3.0 * i), 0.002, -0.001, 0.003;
    est.push_back({t + 0.003 + est_offset, se3::exp(noise) * gt.back().T_world_cam});
  }
  writeTumTrajectory((dir / "gt.txt").string(), gt);
  writeTumTrajectory((dir / "est.txt").string(), est);
}

std::set<std::string> keysOf(const nlohmann::json& j) {
  std::set<std::string> keys;
  for (auto it = j.begin(); it != j.end(); ++it) keys.insert(it.key());
  return keys;
}

TEST(EvaluateFiles, WritesJsonWithExactKeysAndPlotsNextToIt) {
  const fs::path dir = test::tempDir();
  writePair(dir);
  EvaluateFilesOptions options;
  options.gt_path = (dir / "gt.txt").string();
  options.est_path = (dir / "est.txt").string();
  options.json_path = (dir / "metrics.json").string();
  const EvaluateFilesResult result = evaluateFiles(options);

  const nlohmann::json j = nlohmann::json::parse(readText(options.json_path));
  const std::set<std::string> stats = {"rmse", "mean", "median", "std", "min", "max"};
  std::set<std::string> ate_keys = stats;
  ate_keys.insert("pairs");
  EXPECT_EQ(keysOf(j), (std::set<std::string>{"ate", "rpe"}));
  EXPECT_EQ(keysOf(j["ate"]), ate_keys);
  EXPECT_EQ(keysOf(j["rpe"]), (std::set<std::string>{"pairs", "trans", "rot_deg", "camera_aligned"}));
  EXPECT_EQ(keysOf(j["rpe"]["camera_aligned"]),
            (std::set<std::string>{"note", "offset_deg", "offset_sigma_deg", "offset_rotvec_deg", "rot_deg"}));
  EXPECT_EQ(keysOf(j["rpe"]["trans"]), stats);
  EXPECT_EQ(keysOf(j["rpe"]["rot_deg"]), stats);
  EXPECT_EQ(j["ate"]["pairs"].get<std::size_t>(), 120u);
  EXPECT_EQ(j["ate"]["rmse"].get<double>(), result.ate.error.rmse);  // full precision in the JSON
  EXPECT_EQ(j["rpe"]["pairs"].get<std::size_t>(), result.rpe.pairs);
  EXPECT_EQ(j["rpe"]["rot_deg"]["max"].get<double>(), result.rpe.rot_deg.max);
  EXPECT_GT(result.ate.error.rmse, 0.001);
  EXPECT_LT(result.ate.error.rmse, 0.05);

  for (const char* name : {"metrics_trajectory.svg", "metrics_errors.svg"}) {
    const std::string svg = readText(dir / name);
    EXPECT_NE(svg.find("<svg"), std::string::npos) << name;
    EXPECT_NE(svg.find("</svg>"), std::string::npos) << name;
    EXPECT_NE(svg.find("<polyline"), std::string::npos) << name;
    EXPECT_FALSE(fs::exists(dir / (std::string(name) + ".tmp")));
  }
  EXPECT_NE(readText(dir / "metrics_trajectory.svg").find("ground truth"), std::string::npos);
  EXPECT_NE(readText(dir / "metrics_errors.svg").find("RPE"), std::string::npos);
  EXPECT_EQ(result.written_files.size(), 3u);
  EXPECT_NE(result.report.find("ate.rmse"), std::string::npos);
  EXPECT_NE(result.report.find("rpe.rot_deg.rmse"), std::string::npos);
}

TEST(EvaluateFiles, PlotDirWithoutJsonUsesTheEstimateStem) {
  const fs::path dir = test::tempDir();
  writePair(dir);
  EvaluateFilesOptions options;
  options.gt_path = (dir / "gt.txt").string();
  options.est_path = (dir / "est.txt").string();
  options.plot_dir = (dir / "plots" / "nested").string();
  const EvaluateFilesResult result = evaluateFiles(options);
  EXPECT_TRUE(fs::exists(dir / "plots" / "nested" / "est_trajectory.svg"));
  EXPECT_TRUE(fs::exists(dir / "plots" / "nested" / "est_errors.svg"));
  EXPECT_EQ(result.written_files.size(), 2u);
}

TEST(EvaluateFiles, OffsetOptionReachesBothMetrics) {
  const fs::path dir = test::tempDir();
  writePair(dir, 0.5);  // estimate stamped 0.5 s late
  EvaluateFilesOptions options;
  options.gt_path = (dir / "gt.txt").string();
  options.est_path = (dir / "est.txt").string();
  const EvaluateFilesResult late = evaluateFiles(options);
  options.ate.offset = options.rpe.offset = -0.5;
  const EvaluateFilesResult corrected = evaluateFiles(options);
  EXPECT_EQ(corrected.ate.pairs, 120u);
  EXPECT_LT(corrected.ate.error.rmse, late.ate.error.rmse);
  EXPECT_LT(corrected.rpe.trans.rmse, late.rpe.trans.rmse);
}

TEST(EvaluateFiles, BadInputIsAnErrorNamingTheFile) {
  const fs::path dir = test::tempDir();
  writePair(dir);
  EvaluateFilesOptions options;
  options.gt_path = (dir / "gt.txt").string();
  options.est_path = (dir / "nope.txt").string();
  try {
    evaluateFiles(options);
    ADD_FAILURE() << "missing file accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("nope.txt"), std::string::npos) << e.what();
  }
  std::ofstream(dir / "empty.txt").close();
  options.est_path = (dir / "empty.txt").string();
  EXPECT_THROW(evaluateFiles(options), Error);

  // No association: the same poses a minute later.
  Trajectory shifted = readTumTrajectory((dir / "gt.txt").string());
  for (auto& p : shifted) p.timestamp += 60.0;
  writeTumTrajectory((dir / "shifted.txt").string(), shifted);
  options.est_path = (dir / "shifted.txt").string();
  try {
    evaluateFiles(options);
    ADD_FAILURE() << "unassociated trajectories accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("associate"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("shifted.txt"), std::string::npos) << e.what();
  }
}

// The command-line binary, when this build has it (it links every module).
TEST(EvalCommand, PrintsMetricsAndExitsTwoOnBadInput) {
  const fs::path binary = fs::path(RGBDSLAM_BIN_DIR) / "rgbdslam";
  if (!fs::exists(binary)) GTEST_SKIP() << binary << " not built";
  const fs::path dir = test::tempDir();
  writePair(dir);
  const std::string base = binary.string() + " eval --gt " + (dir / "gt.txt").string();
  const std::string ok = base + " --est " + (dir / "est.txt").string() + " --delta 10 --delta-unit f --json " +
                         (dir / "m.json").string() + " > " + (dir / "out.txt").string() + " 2>&1";
  ASSERT_EQ(std::system(ok.c_str()), 0) << readText(dir / "out.txt");
  EXPECT_NE(readText(dir / "out.txt").find("ate.rmse"), std::string::npos);
  EXPECT_TRUE(fs::exists(dir / "m_trajectory.svg"));
  const std::string bad = base + " --est " + (dir / "missing.txt").string() + " > /dev/null 2>&1";
  const int status = std::system(bad.c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 2);
  const std::string bad_unit = base + " --est " + (dir / "est.txt").string() + " --delta-unit m > /dev/null 2>&1";
  const int unit_status = std::system(bad_unit.c_str());
  ASSERT_TRUE(WIFEXITED(unit_status));
  EXPECT_EQ(WEXITSTATUS(unit_status), 2);
}

}  // namespace
}  // namespace rgbdslam
