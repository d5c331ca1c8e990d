// computeAte / computeRpe on synthetic trajectories with known answers, and on the evo reference files
// against the TUM scripts' published numbers.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <random>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"
#include "rgbdslam/eval/metrics.h"
#include "test_util.h"

namespace rgbdslam {
namespace {

// A smooth hand-held-like camera path: position on a wobbly loop, orientation turning with it.
Eigen::Isometry3d pathPose(double t) {
  Vector6d xi;
  xi << 1.5 * std::cos(0.4 * t), 1.0 * std::sin(0.4 * t), 1.2 + 0.2 * std::sin(1.3 * t),  //
      0.3 * std::sin(0.7 * t), 0.2 * std::cos(0.5 * t), 0.4 * t;
  return se3::exp(xi);
}

Trajectory sampledPath(double t0, double dt, int n) {
  Trajectory t;
  for (int i = 0; i < n; ++i) t.push_back({t0 + dt * i, pathPose(t0 + dt * i)});
  return t;
}

TEST(ComputeAte, RecoversRigidTransformWithTimestampJitter) {
  const Trajectory gt = sampledPath(1000.0, 0.1, 200);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> jitter(-0.009, 0.009);  // inside the 0.02 s window
  Vector6d xi;
  xi << 0.7, -2.0, 0.4, 0.9, -1.7, 2.4;
  const Eigen::Isometry3d T_est_gt = se3::exp(xi);
  Trajectory est;
  for (const StampedPose& p : gt) est.push_back({p.timestamp + jitter(rng), T_est_gt * p.T_world_cam});

  const AteResult ate = computeAte(gt, est);
  EXPECT_EQ(ate.pairs, 200u);
  EXPECT_LT(ate.error.rmse, 1e-12);
  EXPECT_LT(ate.error.max, 1e-12);
  EXPECT_TRUE(ate.T_gt_est.isApprox(T_est_gt.inverse(), 1e-12));
  ASSERT_EQ(ate.stamps.size(), 200u);
  EXPECT_EQ(ate.stamps.front(), gt.front().timestamp);  // ground-truth stamps of the pairs
  for (std::size_t i = 0; i < ate.pairs; ++i)
    EXPECT_LT((ate.est_aligned_positions[i] - ate.gt_positions[i]).norm(), 1e-12);
}

TEST(ComputeAte, KnownErrorsScaleOffsetAndWindow) {
  // Estimate = ground truth at half scale, stamped 0.5 s late: without correction the stamps pair the
  // wrong poses; an offset of -0.5 s (added to the estimate's stamps) and scale 2 give an exact fit.
  const Trajectory gt = sampledPath(0.0, 0.1, 50);
  Trajectory est;
  for (const StampedPose& p : gt) {
    Eigen::Isometry3d T = p.T_world_cam;
    T.translation() *= 0.5;  // half-scale estimate
    est.push_back({p.timestamp + 0.5, T});
  }
  AteOptions options;
  EXPECT_EQ(computeAte(gt, est, options).pairs, 45u);  // without the offset only 4.5 s of stamps overlap
  options.offset = -0.5;
  options.scale = 2.0;
  const AteResult ate = computeAte(gt, est, options);
  EXPECT_EQ(ate.pairs, 50u);
  EXPECT_LT(ate.error.rmse, 1e-9);
  options.scale = 1.0;  // without the scale the half-size estimate cannot fit
  EXPECT_GT(computeAte(gt, est, options).error.rmse, 0.1);
}

TEST(ComputeAte, UnsortedAndDuplicateInputBehavesLikeTheScriptsDict) {
  Trajectory gt = sampledPath(0.0, 0.1, 30);
  Trajectory est = gt;
  std::swap(est[3], est[17]);
  Trajectory est_with_duplicate = est;
  StampedPose wrong = est[5];
  wrong.T_world_cam.translation() += Eigen::Vector3d(1, 1, 1);
  est_with_duplicate.insert(est_with_duplicate.begin(), wrong);  // earlier duplicate: replaced
  const AteResult ate = computeAte(gt, est_with_duplicate);
  EXPECT_EQ(ate.pairs, 30u);
  EXPECT_LT(ate.error.max, 1e-12);
  est_with_duplicate.push_back(wrong);  // later duplicate: wins, so one pose is now off
  EXPECT_GT(computeAte(gt, est_with_duplicate).error.max, 0.1);
}

TEST(ComputeAte, TooFewAssociationsIsAnError) {
  const Trajectory gt = sampledPath(0.0, 0.1, 30);
  EXPECT_THROW(computeAte(gt, sampledPath(100.0, 0.1, 30)), Error);
  EXPECT_THROW(computeAte(gt, sampledPath(0.0, 0.1, 2)), Error);
  EXPECT_NO_THROW(computeAte(gt, sampledPath(0.0, 0.1, 3)));
  AteOptions nan_window;
  nan_window.max_difference = std::nan("");
  EXPECT_THROW(computeAte(gt, gt, nan_window), Error);
}

TEST(ComputeRpe, SelfIsZeroAndPairCountFollowsTheScript) {
  const Trajectory gt = sampledPath(50.0, 0.1, 50);
  const RpeResult rpe = computeRpe(gt, gt);
  // i + 10 frames = 1 s later; i >= 39 reaches the last stamp (index 49), which the script skips.
  EXPECT_EQ(rpe.pairs, 39u);
  EXPECT_LT(rpe.trans.max, 1e-12);
  EXPECT_LT(rpe.rot_deg.max, 1e-5);  // arccos near 1 magnifies rounding: ~1e-8 rad at worst
  EXPECT_EQ(rpe.stamps.front(), 50.0);
  EXPECT_DOUBLE_EQ(rpe.stamps.back(), 50.0 + 0.1 * 38);
}

// Constant-twist motion T(t) = exp(t xi): the relative motion over a fixed delta is the same everywhere.
void constantTwistPair(const Vector6d& xi_gt, const Vector6d& xi_est, Trajectory& gt, Trajectory& est) {
  gt.clear();
  est.clear();
  for (int i = 0; i <= 100; ++i) {
    const double t = 0.05 * i;
    gt.push_back({t, se3::exp(t * xi_gt)});
    est.push_back({t, se3::exp(t * xi_est)});
  }
}

TEST(ComputeRpe, ConstantTranslationalDrift) {
  // The estimate moves 3% farther: 0.03 m of error over every 1 s pair, and no rotational error.
  Vector6d xi_gt, xi_est;
  xi_gt << 1.0, 0.0, 0.0, 0.0, 0.0, 0.0;
  xi_est << 1.03, 0.0, 0.0, 0.0, 0.0, 0.0;
  Trajectory gt, est;
  constantTwistPair(xi_gt, xi_est, gt, est);
  RpeResult rpe = computeRpe(gt, est);
  EXPECT_EQ(rpe.pairs, 80u);  // i = 0..79 reach i + 20; from 80 on the closest is the last stamp
  EXPECT_NEAR(rpe.trans.min, 0.03, 1e-12);
  EXPECT_NEAR(rpe.trans.max, 0.03, 1e-12);
  EXPECT_NEAR(rpe.trans.rmse, 0.03, 1e-12);
  EXPECT_LT(rpe.rot_deg.max, 1e-5);
  // --scale multiplies the estimate's relative translations: 1/1.03 removes the drift.
  RpeOptions scaled;
  scaled.scale = 1.0 / 1.03;
  EXPECT_LT(computeRpe(gt, est, scaled).trans.max, 1e-12);
  // Half the delta, half the error.
  RpeOptions half;
  half.delta = 0.5;
  rpe = computeRpe(gt, est, half);
  EXPECT_EQ(rpe.pairs, 90u);
  EXPECT_NEAR(rpe.trans.mean, 0.015, 1e-12);
}

// The same path seen from a camera frame turned by a fixed 2 deg (a principal point or hand-eye calibration that
// differs): the TUM RPE charges every pair for it, the camera-aligned diagnostic finds the 2 deg and charges
// nothing; a rotational drift on top stays in the aligned errors.
TEST(ComputeRpe, CameraAlignedRotationFindsAFixedCameraFrameOffset) {
  const Trajectory gt = sampledPath(0.0, 0.05, 200);
  const Eigen::Vector3d axis = Eigen::Vector3d(1.0, 0.3, -0.2).normalized();
  const Eigen::Matrix3d R_gtcam_estcam = Eigen::AngleAxisd(2.0 * std::numbers::pi / 180.0, axis).toRotationMatrix();
  Eigen::Isometry3d T_gtcam_estcam = Eigen::Isometry3d::Identity();
  T_gtcam_estcam.linear() = R_gtcam_estcam;
  Trajectory est;
  for (const StampedPose& p : gt) est.push_back({p.timestamp, p.T_world_cam * T_gtcam_estcam});
  const RpeResult offset = computeRpe(gt, est);
  EXPECT_GT(offset.rot_deg.rmse, 0.2);  // ~0.5 rad of turning per second, seen 2 deg askew
  EXPECT_NEAR(offset.camera_offset_deg, 2.0, 1e-6);
  EXPECT_LT((offset.R_gtcam_estcam - R_gtcam_estcam).norm(), 1e-8);
  EXPECT_LT(offset.rot_deg_camera_aligned.max, 1e-6);
  EXPECT_LT(offset.camera_offset_sigma_deg, 1e-4);  // exact pairs: determined to rounding

  const RpeResult exact = computeRpe(gt, gt);
  EXPECT_LT(exact.camera_offset_deg, 1e-6);
  EXPECT_LT(exact.rot_deg_camera_aligned.max, 1e-6);

  // A drift about the camera's own z (0.02 rad/s) is not a frame offset: it stays.
  Trajectory drifting;
  for (const StampedPose& p : gt) {
    Eigen::Isometry3d drift = Eigen::Isometry3d::Identity();
    drift.linear() = Eigen::AngleAxisd(0.02 * p.timestamp, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    drifting.push_back({p.timestamp, p.T_world_cam * drift * T_gtcam_estcam});
  }
  const RpeResult drift = computeRpe(gt, drifting);
  EXPECT_GT(drift.rot_deg_camera_aligned.rmse, 0.5);
  EXPECT_LT(drift.rot_deg_camera_aligned.rmse, drift.rot_deg.rmse);
}

TEST(ComputeRpe, ConstantRotationalDrift) {
  // Ground truth turns at 0.2 rad/s while moving; the estimate turns at 0.25 rad/s: 0.05 rad per second.
  Vector6d xi_gt, xi_est;
  xi_gt << 1.0, 0.2, 0.0, 0.0, 0.0, 0.2;
  xi_est << 1.0, 0.2, 0.0, 0.0, 0.0, 0.25;
  Trajectory gt, est;
  constantTwistPair(xi_gt, xi_est, gt, est);
  const RpeResult rpe = computeRpe(gt, est);
  EXPECT_EQ(rpe.pairs, 80u);
  const double expected_deg = 0.05 * 180.0 / std::numbers::pi;
  EXPECT_NEAR(rpe.rot_deg.min, expected_deg, 1e-9);
  EXPECT_NEAR(rpe.rot_deg.max, expected_deg, 1e-9);
  EXPECT_NEAR(rpe.rot_deg.std, 0.0, 1e-9);
  // inv(inv(E1) E0) inv(G1) G0 reduces to exp(xi_est) exp(-xi_gt) for a 1 s delta.
  const double expected_trans = (se3::exp(xi_est) * se3::exp(-xi_gt)).translation().norm();
  EXPECT_GT(expected_trans, 0.01);
  EXPECT_NEAR(rpe.trans.min, expected_trans, 1e-9);
  EXPECT_NEAR(rpe.trans.max, expected_trans, 1e-9);
}

TEST(ComputeRpe, FramesUnit) {
  // Irregular stamps: in frames, pair (i, i + 5) is taken whatever the time between them.
  Trajectory gt;
  double t = 0.0;
  for (int i = 0; i < 20; ++i) {
    t += (i % 3 == 0) ? 0.3 : 0.05;
    gt.push_back({t, pathPose(t)});
  }
  RpeOptions frames;
  frames.unit = DeltaUnit::Frames;
  frames.delta = 5;
  const RpeResult rpe = computeRpe(gt, gt, frames);
  EXPECT_EQ(rpe.pairs, 14u);  // i = 0..13; j = 19 (the last index) is skipped
  for (std::size_t k = 0; k < rpe.pairs; ++k) EXPECT_EQ(rpe.stamps[k], gt[k].timestamp);

  // The same trajectory shifted by a constant error in frame 7 only: pairs touching frame 7 see it.
  Trajectory est = gt;
  est[7].T_world_cam.translation() += Eigen::Vector3d(0.1, 0, 0);
  const RpeResult with_error = computeRpe(gt, est, frames);
  int nonzero = 0;
  for (double e : with_error.trans_errors) nonzero += e > 1e-6;
  EXPECT_EQ(nonzero, 2);  // (2, 7) and (7, 12)
}

TEST(ComputeRpe, SkipsPairsTooFarFromGroundTruth) {
  // Ground truth at 0..4 and 10..15 s (median interval 1 s, so 2 s allowed); estimate every second
  // 0..15. Stamp 6 is 2 s from ground truth 4 (kept: the test is "> 2"), stamp 7 is 3 s away (skipped).
  Trajectory gt, est;
  for (int s = 0; s <= 15; ++s) {
    if (s <= 4 || s >= 10) gt.push_back({double(s), pathPose(s)});
    est.push_back({double(s), pathPose(s)});
  }
  const RpeResult rpe = computeRpe(gt, est);
  // Pairs (i, i + 1) for i = 0..13 (j = 15 is the last index), less (6, 7) and (7, 8).
  EXPECT_EQ(rpe.pairs, 12u);
  const std::vector<double> expected_stamps = {0, 1, 2, 3, 4, 5, 8, 9, 10, 11, 12, 13};
  EXPECT_EQ(rpe.stamps, expected_stamps);
}

TEST(ComputeRpe, DisjointTrajectoriesAreAnError) {
  EXPECT_THROW(computeRpe(sampledPath(0.0, 0.1, 50), sampledPath(100.0, 0.1, 50)), Error);
  EXPECT_THROW(computeRpe(sampledPath(0.0, 0.1, 50), sampledPath(0.0, 0.1, 1)), Error);
  EXPECT_THROW(computeRpe(Trajectory{}, sampledPath(0.0, 0.1, 5)), Error);
}

// evo's doc/performance.md: the TUM evaluate_ate.py gives 2223 pairs and ATE rmse 0.008144 m here.
TEST(EvoReference, Fr2DeskOrbMatchesTheTumScript) {
  RGBDSLAM_REQUIRE_DATA(dir, "evo_trajectories");
  const Trajectory gt = readTumTrajectory(dir + "/fr2_desk_groundtruth.txt");
  const Trajectory est = readTumTrajectory(dir + "/fr2_desk_ORB.txt");
  EXPECT_EQ(gt.size(), 20956u);  // 20957 lines, one timestamp twice: the later line wins
  const AteResult ate = computeAte(gt, est);
  EXPECT_EQ(ate.pairs, 2223u);
  EXPECT_NEAR(ate.error.rmse, 0.008144, 5e-7);  // rounds to the script's printed 0.008144
  // Our value and a numpy-free reimplementation of both scripts agree to 1e-9 (see the report).
  EXPECT_NEAR(ate.error.rmse, 0.008143967, 2e-9);
  const RpeResult rpe = computeRpe(gt, est);
  EXPECT_EQ(rpe.pairs, 1998u);
  EXPECT_NEAR(rpe.trans.rmse, 0.007161112, 2e-9);
  EXPECT_NEAR(rpe.rot_deg.rmse, 0.455005423, 2e-8);
}

TEST(EvoReference, Fr1XyzRgbdslamMatchesIndependentReimplementation) {
  RGBDSLAM_REQUIRE_DATA(dir, "evo_trajectories");
  const Trajectory gt = readTumTrajectory(dir + "/freiburg1_xyz-groundtruth.txt");
  const Trajectory est = readTumTrajectory(dir + "/freiburg1_xyz-rgbdslam.txt");
  const AteResult ate = computeAte(gt, est);
  EXPECT_EQ(ate.pairs, 786u);
  EXPECT_NEAR(ate.error.rmse, 0.013473468, 2e-9);
  EXPECT_NEAR(ate.error.median, 0.011175751, 2e-9);
  EXPECT_NEAR(ate.error.std, 0.006068446, 2e-9);
  EXPECT_NEAR(ate.error.max, 0.034727202, 2e-9);
  const RpeResult rpe = computeRpe(gt, est);
  EXPECT_EQ(rpe.pairs, 753u);
  EXPECT_NEAR(rpe.trans.rmse, 0.021217444, 2e-9);
  EXPECT_NEAR(rpe.trans.median, 0.019308593, 2e-9);
  EXPECT_NEAR(rpe.rot_deg.rmse, 0.934480459, 2e-8);
  RpeOptions frames;
  frames.unit = DeltaUnit::Frames;
  frames.delta = 5;
  const RpeResult rpe_frames = computeRpe(gt, est, frames);
  EXPECT_EQ(rpe_frames.pairs, 778u);
  EXPECT_NEAR(rpe_frames.trans.rmse, 0.011196967, 2e-9);
  EXPECT_NEAR(rpe_frames.rot_deg.rmse, 0.569661986, 2e-8);
}

TEST(EvoReference, ShortDriftAndKeyframeEstimates) {
  RGBDSLAM_REQUIRE_DATA(dir, "evo_trajectories");
  const Trajectory gt = readTumTrajectory(dir + "/freiburg1_xyz-groundtruth.txt");
  const AteResult drift = computeAte(gt, readTumTrajectory(dir + "/freiburg1_xyz-rgbdslam_drift_short.txt"));
  EXPECT_EQ(drift.pairs, 40u);
  EXPECT_NEAR(drift.error.rmse, 0.008189946, 2e-9);
  const Trajectory kf = readTumTrajectory(dir + "/freiburg1_xyz-ORB_kf_mono.txt");
  EXPECT_EQ(computeAte(gt, kf).pairs, 32u);
  EXPECT_NEAR(computeAte(gt, kf).error.rmse, 0.024301632, 2e-9);
  const RpeResult rpe = computeRpe(gt, kf);
  EXPECT_EQ(rpe.pairs, 30u);
  EXPECT_NEAR(rpe.trans.rmse, 0.031423133, 2e-9);
}

}  // namespace
}  // namespace rgbdslam
