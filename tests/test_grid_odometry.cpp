// The hypothesis grid (seed 001 Eq. 1-3) and the grid / grid+icp trackers against synthetic ground truth.
#include <gtest/gtest.h>

#include <cstdio>

#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/odometry/grid_tracker.h"
#include "rgbdslam/odometry/tracker.h"
#include "rgbdslam/synth/generator.h"

using namespace rgbdslam;

namespace {

Eigen::Isometry3d motion(const Eigen::Vector3d& t, const Eigen::Vector3d& phi_deg) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = so3::exp(phi_deg * M_PI / 180.0);
  T.translation() = t;
  return T;
}

GridFrame prepare(const RgbdFrame& f, const PinholeCamera& camera, const GridOptions& grid) {
  return prepareGridFrame(f.depth, camera, PyramidOptions{}, grid);
}

}  // namespace

TEST(HypothesisGrid, FindsAKnownMotionWithinOneGridStep) {
  synth::SynthOptions so;
  so.frames = 1;
  const synth::Generator gen(so);
  const PinholeCamera camera = gen.sensor().camera;
  const Eigen::Isometry3d T_world_ref = gen.groundTruth()[0].T_world_cam;
  const Eigen::Isometry3d T_ref_cur = motion({0.035, -0.02, 0.045}, {2.5, -6.0, 3.5});
  GridOptions grid;
  // Rotation steps must be fine: 1 deg moves a contour 2 m away by 3.5 cm, so a coarser rotation grid trades
  // rotation against translation along the likelihood's ridge.
  grid.translation_range = {0.06, 0.06, 0.06};
  grid.translation_steps = {3, 3, 3};  // 6 cm steps
  grid.rotation_range_deg = {6, 6, 6};
  grid.rotation_steps = {7, 7, 7};  // 2 deg steps
  grid.refinements = 0;
  const GridFrame ref = prepare(gen.renderAt(T_world_ref), camera, grid);
  const GridFrame cur = prepare(gen.renderAt(T_world_ref * T_ref_cur), camera, grid);
  ASSERT_GT(cur.features.x.size(), 200u);
  const GridSearchResult r = searchHypothesisGrid(cur.features, ref.features, Eigen::Isometry3d::Identity(), grid);
  ASSERT_TRUE(r.valid) << r.failure;
  EXPECT_EQ(r.hypotheses, 9261);
  std::printf("samples %zu, L(truth) %.5f L(winner) %.5f L(identity) %.5f, %.1f ms\n", cur.features.x.size(),
              scoreHypothesis(cur.features, ref.features, T_ref_cur, grid).likelihood, r.likelihood,
              scoreHypothesis(cur.features, ref.features, Eigen::Isometry3d::Identity(), grid).likelihood, r.ms);
  const Eigen::Vector3d dt = r.T_ref_cur.translation() - T_ref_cur.translation();
  const Eigen::Vector3d dphi = so3::log(r.T_ref_cur.linear()) - so3::log(T_ref_cur.linear());
  std::printf("grid winner: translation error %.3f %.3f %.3f m, rotation error %.2f %.2f %.2f deg, L = %.4f\n", dt.x(),
              dt.y(), dt.z(), dphi.x() * 180 / M_PI, dphi.y() * 180 / M_PI, dphi.z() * 180 / M_PI, r.likelihood);
  for (int a = 0; a < 3; ++a) {
    EXPECT_LE(std::abs(dt[a]), 0.06 + 1e-9) << "translation axis " << a;
    EXPECT_LE(std::abs(dphi[a]), 2.0 * M_PI / 180 + 1e-9) << "rotation axis " << a;
  }
  // The winner beats the truth's nearest cells and no cell scores above the brute-force twin's value.
  EXPECT_NEAR(r.likelihood, scoreHypothesis(cur.features, ref.features, r.T_ref_cur, grid).likelihood, 1e-9);
  EXPECT_GT(scoreHypothesis(cur.features, ref.features, T_ref_cur, grid).likelihood,
            scoreHypothesis(cur.features, ref.features, Eigen::Isometry3d::Identity(), grid).likelihood);

  // Coarse to fine: two refinements bring the winner well inside one coarse step.
  grid.refinements = 2;
  const GridSearchResult fine = searchHypothesisGrid(cur.features, ref.features, Eigen::Isometry3d::Identity(), grid);
  const double t_err = (fine.T_ref_cur.translation() - T_ref_cur.translation()).norm();
  const double r_err = so3::angle(fine.T_ref_cur.linear().transpose() * T_ref_cur.linear());
  std::printf("refined: translation error %.4f m, rotation error %.3f deg, L = %.5f\n", t_err, r_err * 180 / M_PI,
              fine.likelihood);
  EXPECT_GE(fine.likelihood, r.likelihood);
  EXPECT_LT(t_err, 0.02);
  EXPECT_LT(r_err, 1.0 * M_PI / 180);

  // Refinement rounds of 3 values per axis (the recovery's grid): 3^6 hypotheses a round, each round halving the
  // cell, so three of them reach about the resolution of two 3 x 7 rounds; the winner is as close to the truth,
  // and a round never loses the previous winner (odd counts keep it in the next grid).
  grid.refinement_steps = 3;
  grid.refinements = 3;
  const GridSearchResult cheap = searchHypothesisGrid(cur.features, ref.features, Eigen::Isometry3d::Identity(), grid);
  ASSERT_TRUE(cheap.valid) << cheap.failure;
  EXPECT_EQ(cheap.hypotheses, 9261 + 3 * 729);
  const double t_cheap = (cheap.T_ref_cur.translation() - T_ref_cur.translation()).norm();
  const double r_cheap = so3::angle(cheap.T_ref_cur.linear().transpose() * T_ref_cur.linear());
  std::printf("refined by 3-step rounds: translation error %.4f m, rotation error %.3f deg, L = %.5f\n", t_cheap,
              r_cheap * 180 / M_PI, cheap.likelihood);
  EXPECT_GE(cheap.likelihood, r.likelihood);
  EXPECT_LT(t_cheap, 0.02);
  EXPECT_LT(r_cheap, 1.0 * M_PI / 180);
  for (const int bad : {1, 4, 17}) {  // even counts would drop the last winner from the next grid
    grid.refinement_steps = bad;
    EXPECT_THROW(searchHypothesisGrid(cur.features, ref.features, Eigen::Isometry3d::Identity(), grid), Error) << bad;
  }
}

TEST(HypothesisGrid, FastKernelAgreesWithTheScalarTwin) {
  synth::SynthOptions so;
  so.frames = 1;
  const synth::Generator gen(so);
  const Eigen::Isometry3d T_world_ref = gen.groundTruth()[0].T_world_cam;
  GridOptions grid;
  grid.translation_range = {0.06, 0.06, 0.06};
  grid.translation_steps = {3, 3, 3};
  grid.rotation_range_deg = {6, 6, 6};
  grid.rotation_steps = {3, 3, 3};
  grid.refinements = 0;
  for (const bool bresenham : {false, true}) {
    grid.bresenham = bresenham;
    const GridFrame ref = prepare(gen.renderAt(T_world_ref), gen.sensor().camera, grid);
    const GridFrame cur = prepare(gen.renderAt(T_world_ref * motion({0.05, 0, -0.04}, {0, 5, -4})),
                                  gen.sensor().camera, grid);
    const Eigen::Isometry3d centre = motion({0.01, 0.0, 0.0}, {1, 0, 0});
    const GridSearchResult r = searchHypothesisGrid(cur.features, ref.features, centre, grid);
    // Brute force over the same 729 cells with the double-precision twin.
    double best = -1;
    for (int i = 0; i < 729; ++i) {
      int k = i;
      Eigen::Vector3d t, phi;
      for (int a = 0; a < 3; ++a, k /= 3) phi[a] = (k % 3 - 1) * 6.0;
      for (int a = 0; a < 3; ++a, k /= 3) t[a] = (k % 3 - 1) * 0.06;
      best = std::max(best, scoreHypothesis(cur.features, ref.features, centre * motion(t, phi), grid).likelihood);
    }
    EXPECT_NEAR(r.likelihood, best, 1e-5) << (bresenham ? "bresenham" : "samples");
  }
}

namespace {

struct SequenceError {
  double ate = 0;
  int failures = 0;
};

/// Tracks every `stride`-th frame of `gen` and returns the ATE against ground truth.
SequenceError track(const synth::Generator& gen, int stride, const TrackerConfig& config) {
  auto tracker = makeTracker(config, gen.sensor().camera);
  Trajectory est, gt;
  SequenceError out;
  for (int k = 0; k < gen.frames(); k += stride) {
    const TrackingResult r = trackAndCommit(*tracker, gen.render(k));
    EXPECT_TRUE(se3::isValid(r.T_world_cam, 1e-6));
    if (!r.tracked) ++out.failures;
    est.push_back({gen.timestamp(k), r.T_world_cam});
    gt.push_back(gen.groundTruth()[std::size_t(k)]);
  }
  out.ate = computeAte(gt, est).error.rmse;
  return out;
}

}  // namespace

TEST(GridTracker, GridPlusIcpTracksLargeRotationsWherePlainIcpDoesNot) {
  synth::SynthOptions so;
  so.trajectory = "fast-rotation";
  so.frames = 45;
  so.noise = "none";
  const synth::Generator gen(so);
  const int stride = 5;  // 6 Hz: up to ~15 deg between the frames tracked
  TrackerConfig icp;
  icp.motion_model = MotionModelKind::None;  // no prior: each frame starts from the previous pose
  TrackerConfig grid = icp;
  grid.name = "grid+icp";
  grid.grid.translation_range = {0.03, 0.03, 0.03};
  grid.grid.translation_steps = {3, 3, 3};
  grid.grid.rotation_range_deg = {15, 15, 15};
  grid.grid.rotation_steps = {7, 7, 7};
  grid.grid.refinements = 1;
  const SequenceError e_icp = track(gen, stride, icp);
  const SequenceError e_grid = track(gen, stride, grid);
  std::printf("fast rotation every %d frames: ATE icp-p2l-projective %.4f m (%d failures), grid+icp %.4f m (%d)\n",
              stride, e_icp.ate, e_icp.failures, e_grid.ate, e_grid.failures);
  EXPECT_LT(e_grid.ate, 0.02);
  EXPECT_GT(e_icp.ate, 2 * e_grid.ate);
}

TEST(GridTracker, FactoryBuildsBothAndRejectsBadGrids) {
  TrackerConfig c;
  for (const char* name : {"grid", "grid+icp"}) {
    c.name = name;
    EXPECT_EQ(makeTracker(c, sensorPreset("tum_fr1").camera)->name(), name);
  }
  c.grid.rotation_steps[1] = 0;
  EXPECT_THROW(makeTracker(c, sensorPreset("tum_fr1").camera), Error);
}
