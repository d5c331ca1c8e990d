// Recovery and the Kalman prior through `rgbdslam run`'s pipeline: run.json lists recovered frames next to the
// tracking failures, and the tracker.robust keys round-trip through YAML.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "test_util.h"

using namespace rgbdslam;

TEST(RecoveryPipeline, RobustKeysRoundTripThroughYaml) {
  RunOptions o;
  applyYamlConfig(
      "tracker:\n  motion_model: kalman\n  robust:\n    recovery: {enabled: false, widening: 3, grid_refinement_steps: 5}\n"
      "    features: {detector: sift, min_inliers: 15}\n    health: {max_rmse: 0.02}\n"
      "    kalman: {acceleration_sigma: 2.5}\n",
      "test.yaml", o);
  EXPECT_EQ(o.tracker.motion_model, MotionModelKind::Kalman);
  EXPECT_FALSE(o.tracker.robust.recovery.enabled);
  EXPECT_EQ(o.tracker.robust.recovery.widening, 3.0);
  EXPECT_EQ(o.tracker.robust.recovery.grid_refinement_steps, 5);
  EXPECT_EQ(o.tracker.robust.features.detector, "sift");
  EXPECT_EQ(o.tracker.robust.features.min_inliers, 15);
  EXPECT_EQ(o.tracker.robust.health.max_rmse, 0.02);
  EXPECT_EQ(o.tracker.robust.kalman.acceleration_sigma, 2.5);
  RunOptions back;
  applyYamlConfig(configToYaml(o), "printed", back);
  EXPECT_EQ(configToJson(back), configToJson(o));
  EXPECT_NE(test::errorOf([&] { applyYamlConfig("tracker: {robust: {features: {detector: surf}}}", "x.yaml", o); })
                .find("surf"),
            std::string::npos);
  RunOptions even;  // an even count would drop the last winner from the refinement's grid
  EXPECT_NE(test::errorOf([&] {
              applyYamlConfig("tracker: {robust: {recovery: {grid_refinement_steps: 4}}}", "x.yaml", even);
            }).find("grid_refinement_steps must be 0"),
            std::string::npos);
  EXPECT_NE(test::errorOf([&] { applyYamlConfig("tracker: {robust: {recovery: {enable: true}}}", "x.yaml", o); })
                .find("tracker.robust.recovery.enable"),
            std::string::npos);
}

TEST(RecoveryPipeline, RunJsonListsRecoveredFramesAndFailures) {
  for (const char* tracker : {"icp-p2l-projective", "features+icp"}) {
    RunOptions o;
    o.dataset = "synthetic:room:handheld";
    o.synthetic_frames = 6;
    o.synthetic_noise = "none";
    o.quiet = true;
    o.tracker.name = tracker;
    o.tracker.motion_model = MotionModelKind::Kalman;
    o.out = test::tempDir(tracker).string();
    const RunSummary s = runOdometry(o);
    EXPECT_EQ(s.frames, 6u);
    ASSERT_TRUE(s.report.contains("recovered_frames"));
    EXPECT_TRUE(s.report.at("recovered_frames").is_array());
    EXPECT_EQ(s.report.at("tracking_failures").size(), 0u) << tracker;
    ASSERT_TRUE(s.ate_rmse.has_value());
    EXPECT_LT(*s.ate_rmse, 0.005) << tracker;
    EXPECT_EQ(s.report.at("config").at("tracker").at("robust").at("recovery").at("enabled"), true);
  }
}
