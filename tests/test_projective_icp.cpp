// Projective point-to-plane ICP: Jacobian vs numeric differentiation, exact recovery of known motions,
// graceful failure on degenerate geometry, and a real TUM frame pair against ground truth.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/odometry/projective_icp.h"
#include "scene_fixture.h"
#include "test_util.h"

using namespace rgbdslam;

namespace {

Eigen::Isometry3d motion(double tx, double ty, double tz, double rx, double ry, double rz) {
  Vector6d xi;
  xi << tx, ty, tz, rx, ry, rz;
  return se3::exp(xi);
}

FramePyramid pyramidAt(const Eigen::Isometry3d& T_world_cam, double cube_half = test::kCubeHalf) {
  const PinholeCamera cam = test::testCamera();
  const DepthImage d = test::renderPlanes(cam, T_world_cam, test::boxRoom(), test::kCubeCentre, cube_half);
  PyramidOptions options;
  options.bilateral.radius = 0;  // exact data: smoothing would only bend the planes at the corners
  return buildFramePyramid(d, cam, options);
}

}  // namespace

TEST(ProjectiveIcp, PointToPlaneJacobianMatchesNumeric) {
  const Eigen::Vector3f q(0.3f, -0.4f, 2.1f), m(0.31f, -0.38f, 2.05f);
  const Eigen::Vector3f n = Eigen::Vector3f(0.2f, 0.1f, -1.0f).normalized();
  const Eigen::Matrix<float, 1, 6> J = pointToPlaneJacobian(q, n);
  for (int k = 0; k < 6; ++k) {
    const double h = 1e-6;
    Vector6d d = Vector6d::Zero();
    d[k] = h;
    const double rp = n.cast<double>().dot(se3::exp(d) * q.cast<double>() - m.cast<double>());
    const double rm = n.cast<double>().dot(se3::exp(-d) * q.cast<double>() - m.cast<double>());
    EXPECT_NEAR(J[k], (rp - rm) / (2 * h), 1e-5) << k;
  }
}

TEST(ProjectiveIcp, RecoversKnownMotion) {
  const Eigen::Isometry3d T_world_ref = Eigen::Isometry3d::Identity();
  const Eigen::Isometry3d T_ref_cur = motion(0.03, -0.02, 0.04, 0.02, -0.03, 0.015);
  const FramePyramid ref = pyramidAt(T_world_ref), cur = pyramidAt(T_world_ref * T_ref_cur);
  const IcpResult r = alignProjectivePointToPlane(cur, ref, Eigen::Isometry3d::Identity(), {});
  ASSERT_TRUE(r.valid) << r.failure;
  const Eigen::Isometry3d E = T_ref_cur.inverse() * r.T_target_source;
  EXPECT_LT(E.translation().norm(), 1e-4);
  EXPECT_LT(so3::angle(E.linear()) * 180 / M_PI, 0.01);
  EXPECT_GT(r.inlier_ratio, 0.8);
  EXPECT_LT(r.rmse, 1e-3);
  // Information is symmetric positive definite.
  EXPECT_LT((r.information - r.information.transpose()).norm(), 1e-6 * r.information.norm());
  EXPECT_GT(Eigen::SelfAdjointEigenSolver<Matrix6d>(r.information).eigenvalues().minCoeff(), 0.0);
}

// Per-level strides (the frame-to-model tracker's mapping.icp_strides) subsample the source: fewer pairs,
// the same motion.
TEST(ProjectiveIcp, LevelStridesSubsampleTheSourceAndStillRecoverMotion) {
  const Eigen::Isometry3d T_ref_cur = motion(0.03, -0.02, 0.04, 0.02, -0.03, 0.015);
  const FramePyramid ref = pyramidAt(Eigen::Isometry3d::Identity()), cur = pyramidAt(T_ref_cur);
  ProjectiveIcpOptions dense, strided;
  dense.level_strides = {1, 1, 1};
  strided.level_strides = {3, 2, 1};
  const IcpResult a = alignProjectivePointToPlane(cur, ref, Eigen::Isometry3d::Identity(), dense);
  const IcpResult b = alignProjectivePointToPlane(cur, ref, Eigen::Isometry3d::Identity(), strided);
  ASSERT_TRUE(a.valid) << a.failure;
  ASSERT_TRUE(b.valid) << b.failure;
  // inliers are those of the last iteration at level 0: stride 3 keeps about a ninth of them.
  EXPECT_LT(double(b.inliers), 0.15 * double(a.inliers));
  EXPECT_GT(double(b.inliers), 0.08 * double(a.inliers));
  // Nearest-pixel association quantises the pairs (next test: 0.3 mm); the strided solution lands 0.13 mm off
  // with the default depth weighting z^-3 (0.10 mm with z^-2, which weighs the far walls more).
  const Eigen::Isometry3d E = T_ref_cur.inverse() * b.T_target_source;
  EXPECT_LT(E.translation().norm(), 2e-4);
  EXPECT_LT(so3::angle(E.linear()) * 180 / M_PI, 0.01);
}

// The reported rmse is the pairs' point-to-plane distance in metres, whatever weights the solver uses: the room's
// depths are 1.7-3 m, where z^-3 weights are 0.04-0.2, so a weighted rmse would read about a third of it.
TEST(ProjectiveIcp, RmseIsInMetresWhateverTheDepthWeighting) {
  const PinholeCamera cam = test::testCamera();
  const Eigen::Isometry3d T_ref_cur = motion(0.01, 0.0, 0.02, 0.0, 0.01, 0.0);
  DepthImage noisy = test::renderPlanes(cam, T_ref_cur, test::boxRoom(), test::kCubeCentre, test::kCubeHalf);
  std::uint32_t state = 12345u;
  for (int v = 0; v < noisy.height(); ++v)
    for (int u = 0; u < noisy.width(); ++u) {
      state = state * 1664525u + 1013904223u;  // uniform in +-2 mm: rms 1.15 mm along the view
      if (noisy(u, v) > 0.0f) noisy(u, v) += (float(state >> 8) / float(1u << 24) - 0.5f) * 0.004f;
    }
  PyramidOptions po;
  po.bilateral.radius = 0;
  const FramePyramid ref = pyramidAt(Eigen::Isometry3d::Identity()), cur = buildFramePyramid(noisy, cam, po);
  double rmse[2] = {};
  for (const int k : {0, 1}) {
    ProjectiveIcpOptions o;
    o.depth_weight_power = k == 0 ? 0.0f : 3.0f;
    const IcpResult r = alignProjectivePointToPlane(cur, ref, Eigen::Isometry3d::Identity(), o);
    ASSERT_TRUE(r.valid) << r.failure;
    rmse[k] = r.rmse;
  }
  EXPECT_GT(rmse[0], 0.5e-3);
  EXPECT_LT(rmse[0], 1.5e-3);
  EXPECT_NEAR(rmse[1], rmse[0], 0.1 * rmse[0]);
}

TEST(ProjectiveIcp, InitialGuessAtTheSolutionStaysThere) {
  const Eigen::Isometry3d T_ref_cur = motion(0.01, 0.0, 0.02, 0.0, 0.01, 0.0);
  const FramePyramid ref = pyramidAt(Eigen::Isometry3d::Identity()), cur = pyramidAt(T_ref_cur);
  const IcpResult r = alignProjectivePointToPlane(cur, ref, T_ref_cur, {});
  ASSERT_TRUE(r.valid);
  // Nearest-pixel association quantises the pairs, so the solution may move by a fraction of a millimetre.
  EXPECT_LT((r.T_target_source.matrix() - T_ref_cur.matrix()).norm(), 3e-4);
}

TEST(ProjectiveIcp, SinglePlaneIsDegenerateButFinite) {
  const PinholeCamera cam = test::testCamera();
  const std::vector<test::Plane> wall{{{0, 0, 1}, 2.0}};
  const DepthImage d0 = test::renderPlanes(cam, Eigen::Isometry3d::Identity(), wall);
  const DepthImage d1 = test::renderPlanes(cam, motion(0.05, 0, 0, 0, 0, 0), wall);
  const IcpResult r = alignProjectivePointToPlane(buildFramePyramid(d1, cam, {}), buildFramePyramid(d0, cam, {}),
                                                  Eigen::Isometry3d::Identity(), {});
  EXPECT_FALSE(r.valid);
  EXPECT_NE(r.failure.find("degenerate"), std::string::npos) << r.failure;
  EXPECT_TRUE(r.T_target_source.matrix().allFinite());
}

TEST(ProjectiveIcp, EmptyFrameFailsCleanly) {
  const PinholeCamera cam = test::testCamera();
  const FramePyramid empty = buildFramePyramid(DepthImage(cam.width, cam.height, 0.0f), cam, {});
  const IcpResult r = alignProjectivePointToPlane(empty, pyramidAt(Eigen::Isometry3d::Identity()),
                                                  Eigen::Isometry3d::Identity(), {});
  EXPECT_FALSE(r.valid);
  EXPECT_TRUE(r.T_target_source.isApprox(Eigen::Isometry3d::Identity()));
}

TEST(ProjectiveIcp, RealTumPairAgainstGroundTruth) {
  RGBDSLAM_REQUIRE_DATA(folder, "tum_fr1_xyz_pair");
  const TumDataset dataset(folder);
  ASSERT_EQ(dataset.size(), 2u);
  ASSERT_TRUE(dataset.groundTruth().has_value());
  const SensorConfig& sensor = dataset.sensor();
  const UndistortMap map = makeUndistortMap(sensor.camera);
  const RgbdFrame f0 = dataset.load(0), f1 = dataset.load(1);
  const FramePyramid p0 = buildFramePyramid(undistortDepth(f0.depth, map), sensor.camera.ideal(), {});
  const FramePyramid p1 = buildFramePyramid(undistortDepth(f1.depth, map), sensor.camera.ideal(), {});
  Eigen::Isometry3d T_w0, T_w1;
  ASSERT_TRUE(interpolatePose(*dataset.groundTruth(), f0.timestamp, T_w0));
  ASSERT_TRUE(interpolatePose(*dataset.groundTruth(), f1.timestamp, T_w1));
  const Eigen::Isometry3d T_01_gt = T_w0.inverse() * T_w1;
  const IcpResult r = alignProjectivePointToPlane(p1, p0, Eigen::Isometry3d::Identity(), {});
  ASSERT_TRUE(r.valid) << r.failure;
  const Eigen::Isometry3d E = T_01_gt.inverse() * r.T_target_source;
  // 0.1 s of fr1/xyz: 3.7 cm and 2.2 deg of ground-truth motion. Measured here: 2.1 mm and 1.0 deg of
  // error (every preprocessing variant lands within 0.02 deg of that rotation, so part of it may be
  // ground-truth timing; not yet explained). The bounds hold the tracker to what it reaches today.
  EXPECT_LT(E.translation().norm(), 0.005) << "gt motion " << T_01_gt.translation().norm() << " m";
  EXPECT_LT(so3::angle(E.linear()) * 180 / M_PI, 1.2);
}
