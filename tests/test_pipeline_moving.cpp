// The pipeline with tracker.mask_moving on the synthetic moving-object scene.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "test_util.h"

namespace fs = std::filesystem;
using namespace rgbdslam;

TEST(PipelineMoving, MaskMovingWritesTargets) {
  const fs::path out = test::tempDir();
  RunOptions o;
  applyYamlConfig("dataset: synthetic:room-mover:handheld\ntracker:\n  mask_moving: true\n  mask:\n    reference_gaps: [1, 3]\n",
                  "test.yaml", o);
  EXPECT_EQ(o.tracker.mask.reference_gaps, (std::vector<int>{1, 3}));
  o.synthetic_frames = 6;
  o.synthetic_noise = "none";
  o.out = out.string();
  o.quiet = true;
  const RunSummary s = runOdometry(o);
  EXPECT_EQ(s.frames, 6u);
  std::ifstream f(out / "run.json");
  const nlohmann::json report = nlohmann::json::parse(f);
  EXPECT_GE(report.at("targets").at("count").get<int>(), 1);
  EXPECT_GT(report.at("targets").at("mean_masked_fraction").get<double>(), 0.05);
  std::ifstream targets(out / "targets.txt");
  ASSERT_TRUE(targets.good());
  std::string line;
  int samples = 0;
  while (std::getline(targets, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    double t, x, y, z, qx, qy, qz, qw;
    int id;
    EXPECT_TRUE(static_cast<bool>(ss >> t >> x >> y >> z >> qx >> qy >> qz >> qw >> id)) << line;
    ++samples;
  }
  EXPECT_GE(samples, 4);
  // A bad option is an error naming it, not a crash.
  o.tracker.mask.reference_gaps = {0};
  EXPECT_THROW(runOdometry(o), Error);
}
