// Tests of the ICP-family registration engine (seed 000 Eq. 3-8, Sect. 4.1; seed 003 Sect. III; GICP; NICP).
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include <cmath>
#include <random>
#include <tuple>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/preprocess/frame_pyramid.h"
#include "rgbdslam/registration/registration.h"
#include "test_util.h"

namespace rgbdslam {
namespace {

constexpr double kDeg = M_PI / 180.0;

double translationError(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B) {
  return (A.inverse() * B).translation().norm();
}
double rotationErrorDeg(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B) {
  return so3::angle((A.inverse() * B).linear()) / kDeg;
}

/// A rigid motion with the given rotation angle about a random axis and translation of the given length.
Eigen::Isometry3d randomMotion(std::mt19937& rng, double angle, double translation) {
  std::normal_distribution<double> n(0.0, 1.0);
  const Eigen::Vector3d axis = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
  const Eigen::Vector3d dir = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
  Vector6d xi;
  xi << translation * dir, angle * axis;
  return se3::exp(xi);
}

/// A synthetic "room corner" seen from the origin: a back wall, a floor and a side wall, each a heightfield with
/// smooth bumps (so no direction slides), with analytic normals facing the camera and a smooth colour pattern.
RegistrationCloud cornerCloud(int count, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u01(-0.4, 0.4);
  std::uniform_int_distribution<int> face(0, 2);
  RegistrationCloud c;
  for (int i = 0; i < count; ++i) {
    const double a = u01(rng), b = u01(rng);
    const int f = face(rng);
    // Surface w = w0 + h(a, b) with h = A sin(fa a + 0.3) cos(fb b); axes (a, b, w) differ per face.
    const double A = 0.03, fa = 5.0 + f, fb = 4.0 + 0.5 * f;
    const double h = A * std::sin(fa * a + 0.3) * std::cos(fb * b);
    const double ha = A * fa * std::cos(fa * a + 0.3) * std::cos(fb * b);
    const double hb = -A * fb * std::sin(fa * a + 0.3) * std::sin(fb * b);
    Eigen::Vector3d p, n;
    if (f == 0) {  // back wall z = 1.4 + h(x, y)
      p = {a, b, 1.4 + h};
      n = Eigen::Vector3d(-ha, -hb, 1.0);
    } else if (f == 1) {  // floor y = 0.45 + h(x, z)
      p = {a, 0.45 + h, 1.0 + b};
      n = Eigen::Vector3d(-ha, 1.0, -hb);
    } else {  // side wall x = -0.45 + h(y, z)
      p = {-0.45 + h, a, 1.0 + b};
      n = Eigen::Vector3d(1.0, -ha, -hb);
    }
    n.normalize();
    if (n.dot(p) > 0) n = -n;  // face the camera
    Landmarks& l = c.landmarks;
    l.x.push_back(float(p.x()));
    l.y.push_back(float(p.y()));
    l.z.push_back(float(p.z()));
    const double r = 0.34 + 0.15 * std::sin(9.0 * a), g = 0.33 + 0.15 * std::cos(7.0 * b), bl = 0.33;
    const double s = r + g + bl;
    l.r.push_back(float(r / s));
    l.g.push_back(float(g / s));
    l.b.push_back(float(bl / s));
    l.u.push_back(0);
    l.v.push_back(0);
    c.normals.push_back(n.cast<float>());
  }
  return c;
}

/// The cloud mapped by T (positions and normals), with optional Gaussian position noise (metres).
RegistrationCloud transformed(const RegistrationCloud& c, const Eigen::Isometry3d& T, double noise = 0.0,
                              std::uint32_t seed = 7) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  RegistrationCloud out = c;
  for (std::size_t i = 0; i < c.size(); ++i) {
    Eigen::Vector3d p = T * Eigen::Vector3d(c.landmarks.x[i], c.landmarks.y[i], c.landmarks.z[i]);
    if (noise > 0) p += Eigen::Vector3d(n(rng), n(rng), n(rng)) * noise;
    out.landmarks.x[i] = float(p.x());
    out.landmarks.y[i] = float(p.y());
    out.landmarks.z[i] = float(p.z());
    out.normals[i] = (T.linear() * c.normals[i].cast<double>()).cast<float>();
  }
  return out;
}

// ---- Jacobians against central differences of a left perturbation exp(delta) T.

template <class Residual>
Eigen::MatrixXd numericJacobian(const Eigen::Isometry3d& T, Residual&& residual) {
  const double h = 1e-6;
  const Eigen::VectorXd r0 = residual(T);
  Eigen::MatrixXd J(r0.size(), 6);
  for (int k = 0; k < 6; ++k) {
    Vector6d d = Vector6d::Zero();
    d[k] = h;
    J.col(k) = (residual(se3::exp(d) * T) - residual(se3::exp(-d) * T)) / (2 * h);
  }
  return J;
}

TEST(RegistrationJacobian, PointToPlaneMatchesCentralDifferences) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Isometry3d T = randomMotion(rng, 0.5, 0.3);
    const Eigen::Vector3d p = Eigen::Vector3d::Random() + Eigen::Vector3d(0, 0, 2);
    const Eigen::Vector3d t = Eigen::Vector3d::Random();
    const Eigen::Vector3d n = Eigen::Vector3d::Random().normalized();
    Eigen::Matrix<double, 1, 6> J;
    pointToPlaneResidual(T * p, t, n, &J);
    const Eigen::MatrixXd Jn = numericJacobian(T, [&](const Eigen::Isometry3d& X) {
      return Eigen::VectorXd::Constant(1, pointToPlaneResidual(X * p, t, n));
    });
    EXPECT_LT((J - Jn).norm(), 1e-6 * (1 + J.norm())) << "trial " << trial;
  }
}

TEST(RegistrationJacobian, GicpMatchesCentralDifferences) {
  std::mt19937 rng(4);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Isometry3d T = randomMotion(rng, 0.5, 0.3);
    const Eigen::Vector3d p = Eigen::Vector3d::Random() + Eigen::Vector3d(0, 0, 2);
    const Eigen::Vector3d t = Eigen::Vector3d::Random();
    const Eigen::Matrix3d Ct = planeCovariance(Eigen::Vector3d::Random().normalized(), 1e-3);
    const Eigen::Matrix3d Cs = planeCovariance(Eigen::Vector3d::Random().normalized(), 1e-3);
    const Eigen::Matrix3d W = gicpWhitening(Ct, T.linear() * Cs * T.linear().transpose());
    // The whitening squares to the inverse of the combined covariance (Segal et al. Eq. 2).
    EXPECT_LT((W.transpose() * W - (Ct + T.linear() * Cs * T.linear().transpose()).inverse()).norm(),
              1e-6 * W.squaredNorm());
    Matrix36d J;
    gicpResidual(T * p, t, W, &J);
    const Eigen::MatrixXd Jn = numericJacobian(T, [&](const Eigen::Isometry3d& X) {
      return Eigen::VectorXd(gicpResidual(X * p, t, W));
    });
    EXPECT_LT((J - Jn).norm(), 1e-6 * (1 + J.norm())) << "trial " << trial;
  }
}

TEST(RegistrationJacobian, NicpMatchesCentralDifferences) {
  std::mt19937 rng(5);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Isometry3d T = randomMotion(rng, 0.5, 0.3);
    const Eigen::Vector3d p = Eigen::Vector3d::Random() + Eigen::Vector3d(0, 0, 2);
    const Eigen::Vector3d ns = Eigen::Vector3d::Random().normalized();
    const Eigen::Vector3d t = Eigen::Vector3d::Random();
    const Eigen::Vector3d nt = Eigen::Vector3d::Random().normalized();
    Matrix6d J;
    nicpResidual(T * p, T.linear() * ns, t, nt, &J);
    const Eigen::MatrixXd Jn = numericJacobian(T, [&](const Eigen::Isometry3d& X) {
      return Eigen::VectorXd(nicpResidual(X * p, X.linear() * ns, t, nt));
    });
    EXPECT_LT((J - Jn).norm(), 1e-6 * (1 + J.norm())) << "trial " << trial;
  }
}

// ---- Every metric x solver recovers a known motion.

using Combination = std::tuple<RegistrationMetric, RegistrationSolver>;

class RegistrationRecovery : public ::testing::TestWithParam<Combination> {
 protected:
  RegistrationOptions options() const {
    RegistrationOptions o;
    o.metric = std::get<0>(GetParam());
    o.solver = std::get<1>(GetParam());
    o.max_distance = 0.2f;
    // Point-to-point converges linearly (tangential sliding), the others quadratically.
    if (o.metric == RegistrationMetric::PointToPoint) o.max_iterations = 60;
    return o;
  }
};

TEST_P(RegistrationRecovery, ExactCopy) {
  std::mt19937 rng(11);
  const RegistrationCloud source = cornerCloud(3000, 1);
  for (int trial = 0; trial < 3; ++trial) {
    const Eigen::Isometry3d T_true = randomMotion(rng, 4.0 * kDeg, 0.03);
    const RegistrationCloud target = transformed(source, T_true);
    const RegistrationResult r = registerClouds(source, target, Eigen::Isometry3d::Identity(), options());
    ASSERT_TRUE(r.valid) << r.failure;
    // Noise-free: exact up to float storage of the points.
    EXPECT_LT(translationError(T_true, r.T_target_source), 1e-4) << "trial " << trial;
    EXPECT_LT(rotationErrorDeg(T_true, r.T_target_source), 0.01) << "trial " << trial;
    EXPECT_GT(r.inlier_ratio, 0.99);
    EXPECT_LT(r.rmse, 1e-4);
    EXPECT_EQ(r.iteration_ms.size(), static_cast<std::size_t>(r.iterations));
    EXPECT_EQ(r.association_ms.size(), static_cast<std::size_t>(r.iterations));
    EXPECT_TRUE(r.information.allFinite());
  }
}

TEST_P(RegistrationRecovery, NoisyCopy) {
  std::mt19937 rng(12);
  const RegistrationCloud source = cornerCloud(3000, 2);
  for (int trial = 0; trial < 3; ++trial) {
    const Eigen::Isometry3d T_true = randomMotion(rng, 4.0 * kDeg, 0.03);
    const RegistrationCloud target = transformed(source, T_true, 0.002, 100 + trial);  // 2 mm per axis
    const RegistrationResult r = registerClouds(source, target, Eigen::Isometry3d::Identity(), options());
    ASSERT_TRUE(r.valid) << r.failure;
    EXPECT_LT(translationError(T_true, r.T_target_source), 1e-3) << "trial " << trial;
    EXPECT_LT(rotationErrorDeg(T_true, r.T_target_source), 0.1) << "trial " << trial;
    // The information is positive definite.
    const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(r.information);
    EXPECT_GT(eig.eigenvalues()[0], 0.0);
    // Point-to-point and point-to-plane residuals are in metres, one noise component per row: the residual
    // variance estimate that scales the information must be the injected (2 mm)^2.
    const RegistrationMetric metric = std::get<0>(GetParam());
    if (metric == RegistrationMetric::PointToPoint || metric == RegistrationMetric::PointToPlane) {
      EXPECT_GT(r.sigma2, 0.7 * 4e-6) << "trial " << trial;
      EXPECT_LT(r.sigma2, 1.4 * 4e-6) << "trial " << trial;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    AllMetricsAndSolvers, RegistrationRecovery,
    ::testing::Values(Combination{RegistrationMetric::PointToPoint, RegistrationSolver::Horn},
                      Combination{RegistrationMetric::PointToPoint, RegistrationSolver::GaussNewton},
                      Combination{RegistrationMetric::PointToPoint, RegistrationSolver::LevenbergMarquardt},
                      Combination{RegistrationMetric::PointToPlane, RegistrationSolver::GaussNewton},
                      Combination{RegistrationMetric::PointToPlane, RegistrationSolver::LevenbergMarquardt},
                      Combination{RegistrationMetric::Generalized, RegistrationSolver::GaussNewton},
                      Combination{RegistrationMetric::Generalized, RegistrationSolver::LevenbergMarquardt},
                      Combination{RegistrationMetric::Nicp, RegistrationSolver::GaussNewton},
                      Combination{RegistrationMetric::Nicp, RegistrationSolver::LevenbergMarquardt}),
    [](const ::testing::TestParamInfo<Combination>& param_info) {
      std::string name = toString(std::get<0>(param_info.param)) + "_" + toString(std::get<1>(param_info.param));
      for (auto& c : name)
        if (c == '-') c = '_';
      return name;
    });

// The fused point-to-plane sums (rank-1 upper triangle per pair) against the generic per-pair 6x6 block path,
// with the Gauss-Newton and Levenberg-Marquardt solvers, a robust kernel, and the 6-D search.
TEST(Registration, FusedPointToPlaneSumsMatchTheGenericBlocks) {
  std::mt19937 rng(31);
  const RegistrationCloud source = cornerCloud(4000, 5);
  for (int trial = 0; trial < 4; ++trial) {
    const Eigen::Isometry3d T_true = randomMotion(rng, 3.0 * kDeg, 0.02);
    const RegistrationCloud target = transformed(source, T_true, 0.002, 300 + trial);
    RegistrationOptions o;
    o.metric = RegistrationMetric::PointToPlane;
    o.solver = trial % 2 ? RegistrationSolver::LevenbergMarquardt : RegistrationSolver::GaussNewton;
    o.kernel = trial >= 2 ? RobustKernel::Huber : RobustKernel::None;
    o.kernel_scale = 0.003;
    o.alpha = trial == 3 ? 0.8f : 0.0f;
    o.search = "kdtree";
    const RegistrationResult fused = registerClouds(source, target, Eigen::Isometry3d::Identity(), o);
    setGenericNormalEquationsForTest(true);
    const RegistrationResult generic = registerClouds(source, target, Eigen::Isometry3d::Identity(), o);
    setGenericNormalEquationsForTest(false);
    ASSERT_TRUE(fused.valid) << fused.failure;
    ASSERT_TRUE(generic.valid) << generic.failure;
    EXPECT_EQ(fused.iterations, generic.iterations) << "trial " << trial;
    EXPECT_EQ(fused.inliers, generic.inliers) << "trial " << trial;
    EXPECT_LT(translationError(fused.T_target_source, generic.T_target_source), 1e-9) << "trial " << trial;
    EXPECT_LT(rotationErrorDeg(fused.T_target_source, generic.T_target_source), 1e-7) << "trial " << trial;
    EXPECT_NEAR(fused.sigma2, generic.sigma2, 1e-9 * generic.sigma2) << "trial " << trial;
    EXPECT_LT((fused.information - generic.information).norm(), 1e-8 * generic.information.norm())
        << "trial " << trial;
  }
}

// The two-stage gate in one registration: from an initial guess off by more than the tight gate, the tight gate
// alone loses the pairs; a few coarse iterations first bring the pose within its reach. The result is judged
// with the tight gate, and a one-stage run with coarse_iterations = 0 is unchanged by the coarse gate's value.
TEST(Registration, CoarseGateStageBringsThePoseWithinTheTightGate) {
  std::mt19937 rng(41);
  const RegistrationCloud source = cornerCloud(4000, 6);
  const Eigen::Isometry3d T_true = randomMotion(rng, 4.0 * kDeg, 0.06);
  const RegistrationCloud target = transformed(source, T_true, 0.001, 17);
  RegistrationOptions tight;
  tight.metric = RegistrationMetric::PointToPlane;
  tight.search = "kdtree";
  tight.max_distance = 0.01f;
  tight.min_inliers = 2000;  // half the cloud: a pose off by centimetres has far fewer pairs within 1 cm
  const RegistrationResult alone = registerClouds(source, target, Eigen::Isometry3d::Identity(), tight);
  EXPECT_FALSE(alone.valid && translationError(T_true, alone.T_target_source) < 1e-3);
  RegistrationOptions staged = tight;
  staged.coarse_iterations = 5;
  staged.coarse_max_distance = 0.15f;
  const RegistrationResult r = registerClouds(source, target, Eigen::Isometry3d::Identity(), staged);
  ASSERT_TRUE(r.valid) << r.failure;
  EXPECT_LT(translationError(T_true, r.T_target_source), 1e-3);
  EXPECT_LT(rotationErrorDeg(T_true, r.T_target_source), 0.05);
  EXPECT_GT(r.inlier_ratio, 0.9);
  // One stage: coarse_max_distance is not used.
  RegistrationOptions one = tight;
  one.coarse_max_distance = 0.5f;
  const RegistrationResult same = registerClouds(source, target, Eigen::Isometry3d::Identity(), one);
  EXPECT_EQ(same.valid, alone.valid);
  EXPECT_EQ(same.iterations, alone.iterations);
  EXPECT_TRUE(same.T_target_source.isApprox(alone.T_target_source, 0.0));
  // Invalid coarse options are errors.
  RegistrationOptions bad = tight;
  bad.coarse_iterations = -1;
  EXPECT_THROW(validate(bad), Error);
}

TEST(Registration, RobustKernelsRejectOutliers) {
  std::mt19937 rng(13);
  RegistrationCloud source = cornerCloud(3000, 3);
  const Eigen::Isometry3d T_true = randomMotion(rng, 3.0 * kDeg, 0.02);
  const RegistrationCloud target = transformed(source, T_true, 0.001);
  // Lift 15 % of the source points 3-6 cm off their surface towards the camera: gross outliers within d_max,
  // all on one side, so a plain least-squares fit is pulled towards the camera.
  std::uniform_real_distribution<double> off(0.03, 0.06);
  for (std::size_t i = 0; i < source.size(); i += 7) {
    const Eigen::Vector3f n = source.normals[i];
    const float d = float(off(rng));
    source.landmarks.x[i] += d * n.x();
    source.landmarks.y[i] += d * n.y();
    source.landmarks.z[i] += d * n.z();
  }
  RegistrationOptions o;
  o.metric = RegistrationMetric::PointToPlane;
  o.max_distance = 0.2f;
  const RegistrationResult plain = registerClouds(source, target, Eigen::Isometry3d::Identity(), o);
  ASSERT_TRUE(plain.valid) << plain.failure;
  for (RobustKernel kernel : {RobustKernel::Huber, RobustKernel::Tukey}) {
    o.kernel = kernel;
    o.kernel_scale = 0.01;
    const RegistrationResult robust = registerClouds(source, target, Eigen::Isometry3d::Identity(), o);
    ASSERT_TRUE(robust.valid) << robust.failure;
    const double e_plain = translationError(T_true, plain.T_target_source);
    const double e_robust = translationError(T_true, robust.T_target_source);
    EXPECT_LT(e_robust, 0.5 * e_plain) << toString(kernel) << ": plain " << e_plain << " robust " << e_robust;
    std::printf("[ registration ] %s: error %.2f mm (no kernel %.2f mm)\n", toString(kernel).c_str(), e_robust * 1e3,
                e_plain * 1e3);
    // Measured: no kernel 13.4 mm; Huber 3.8 mm (bounded but non-zero influence of each outlier); Tukey 0.15 mm
    // (redescending: the outliers get weight 0).
    EXPECT_LT(e_robust, kernel == RobustKernel::Huber ? 5e-3 : 5e-4) << toString(kernel);
  }
}

TEST(Registration, InformationPredictsTheErrorSpread) {
  // Monte Carlo over noise draws: with the left-perturbation error delta = log(T_est T_true^-1), the mean of
  // delta^T information delta is chi-square with 6 degrees of freedom (mean 6) when the information is right in
  // scale, twist order and frame. A wrong order (phi, rho) or a missing sigma^2 puts it orders of magnitude off.
  std::mt19937 rng(18);
  const RegistrationCloud source = cornerCloud(2000, 9);
  const Eigen::Isometry3d T_true = randomMotion(rng, 3.0 * kDeg, 0.02);
  for (RegistrationMetric metric : {RegistrationMetric::PointToPoint, RegistrationMetric::PointToPlane}) {
    RegistrationOptions o;
    o.metric = metric;
    o.max_distance = 0.2f;
    o.max_iterations = 60;
    double mahalanobis_sum = 0.0;
    const int trials = 24;
    for (int trial = 0; trial < trials; ++trial) {
      const RegistrationCloud target = transformed(source, T_true, 0.003, 500 + trial);
      const RegistrationResult r = registerClouds(source, target, T_true, o);
      ASSERT_TRUE(r.valid) << r.failure;
      const Vector6d delta = se3::log(r.T_target_source * T_true.inverse());
      mahalanobis_sum += delta.dot(r.information * delta);
    }
    const double mean = mahalanobis_sum / trials;
    std::printf("[ registration ] %s: mean delta^T I delta = %.2f (expected 6)\n", toString(metric).c_str(), mean);
    EXPECT_GT(mean, 3.0) << toString(metric);
    // Measured: point-to-plane 7.3, point-to-point 9.9 (its nearest neighbours are sometimes not the true
    // partners, which adds error the per-row model does not know about).
    EXPECT_LT(mean, 15.0) << toString(metric);
  }
}

TEST(Registration, RejectionByDeltaAndNormalAngle) {
  std::mt19937 rng(17);
  const RegistrationCloud source = cornerCloud(2000, 8);
  const Eigen::Isometry3d T_true = randomMotion(rng, 3.0 * kDeg, 0.03);
  RegistrationCloud target = transformed(source, T_true);
  RegistrationOptions o;
  o.max_distance = 0.2f;
  // Starting at the answer every pair has Eq. 4 distance ~0, so a tight delta keeps them all...
  o.delta = 1e-3f;
  const RegistrationResult at_truth = registerClouds(source, target, T_true, o);
  ASSERT_TRUE(at_truth.valid) << at_truth.failure;
  EXPECT_GT(at_truth.inlier_ratio, 0.99);
  // ... and starting 3 cm away it rejects nearly everything.
  const RegistrationResult far = registerClouds(source, target, Eigen::Isometry3d::Identity(), o);
  EXPECT_FALSE(far.valid);
  EXPECT_NE(far.failure.find("correspondences"), std::string::npos) << far.failure;
  // Flipping every other target normal: the normal-angle check drops those pairs (point-to-plane still works,
  // its residual is sign-blind, so only the check can see them).
  for (std::size_t i = 0; i < target.size(); i += 2) target.normals[i] = -target.normals[i];
  o.delta = std::numeric_limits<float>::infinity();
  o.max_normal_angle = float(45 * kDeg);
  const RegistrationResult checked = registerClouds(source, target, Eigen::Isometry3d::Identity(), o);
  ASSERT_TRUE(checked.valid) << checked.failure;
  EXPECT_NEAR(checked.inlier_ratio, 0.5, 0.03);
  EXPECT_LT(translationError(T_true, checked.T_target_source), 1e-4);
}

TEST(Registration, NicpCurvatureCheckRejectsDissimilarPairs) {
  std::mt19937 rng(19);
  RegistrationCloud source = cornerCloud(2000, 10);
  const Eigen::Isometry3d T_true = randomMotion(rng, 3.0 * kDeg, 0.02);
  RegistrationCloud target = transformed(source, T_true);
  source.curvature.assign(source.size(), 0.01f);
  target.curvature.assign(target.size(), 0.01f);
  for (std::size_t i = 0; i < target.size(); i += 4) target.curvature[i] = 0.2f;  // a quarter look like edges
  RegistrationOptions o;
  o.metric = RegistrationMetric::Nicp;
  o.max_distance = 0.2f;
  const RegistrationResult unchecked = registerClouds(source, target, Eigen::Isometry3d::Identity(), o);
  o.nicp_max_curvature_ratio = 3.0f;
  const RegistrationResult checked = registerClouds(source, target, Eigen::Isometry3d::Identity(), o);
  ASSERT_TRUE(unchecked.valid && checked.valid) << unchecked.failure << checked.failure;
  EXPECT_GT(unchecked.inlier_ratio, 0.99);
  EXPECT_NEAR(checked.inlier_ratio, 0.75, 0.03);
  EXPECT_LT(translationError(T_true, checked.T_target_source), 1e-4);
}

TEST(Registration, CurvatureIsZeroOnAPlaneAndPositiveOnACorner) {
  // Vertex map of a plane z = 1 with a ridge along u = 10 (two planes at 90 degrees meeting there).
  VertexMap vertices(20, 10, Eigen::Vector3f::Zero());
  for (int v = 0; v < 10; ++v)
    for (int u = 0; u < 20; ++u) {
      const float x = 0.01f * u, y = 0.01f * v;
      vertices(u, v) = Eigen::Vector3f(x, y, u < 10 ? 1.0f : 1.0f + (x - 0.1f));
    }
  RegistrationCloud cloud;
  for (int u : {4, 10}) {
    Landmarks& l = cloud.landmarks;
    l.x.push_back(0);
    l.y.push_back(0);
    l.z.push_back(1);
    l.r.push_back(1.0f / 3);
    l.g.push_back(1.0f / 3);
    l.b.push_back(1.0f / 3);
    l.u.push_back(u);
    l.v.push_back(5);
  }
  fillCurvature(cloud, vertices, 2);
  ASSERT_EQ(cloud.curvature.size(), 2u);
  EXPECT_NEAR(cloud.curvature[0], 0.0f, 1e-5f);
  EXPECT_GT(cloud.curvature[1], 0.01f);
}

// ---- Search backends: the exact ones give brute force's result.

TEST(Registration, ExactSearchBackendsMatchBruteForce) {
  std::mt19937 rng(14);
  const RegistrationCloud source = cornerCloud(2000, 4);
  const Eigen::Isometry3d T_true = randomMotion(rng, 3.0 * kDeg, 0.02);
  const RegistrationCloud target = transformed(source, T_true, 0.002);
  for (float alpha : {0.0f, 0.5f}) {
    RegistrationOptions o;
    o.alpha = alpha;
    o.max_distance = 0.2f;
    o.search = "bf";
    const RegistrationResult reference = registerClouds(source, target, Eigen::Isometry3d::Identity(), o);
    ASSERT_TRUE(reference.valid) << reference.failure;
    EXPECT_LT(translationError(T_true, reference.T_target_source), 2e-3) << "alpha " << alpha;
    for (const std::string backend : {"kdtree", "rbc-exact", "rbc-approx"}) {
      o.search = backend;
      const RegistrationResult r = registerClouds(source, target, Eigen::Isometry3d::Identity(), o);
      ASSERT_TRUE(r.valid) << backend << ": " << r.failure;
      if (backend != "rbc-approx") {
        // Same correspondences every iteration and a deterministic reduction: bit-identical results.
        EXPECT_EQ(r.iterations, reference.iterations) << backend << " alpha " << alpha;
        EXPECT_EQ(r.inliers, reference.inliers) << backend << " alpha " << alpha;
        EXPECT_TRUE(r.T_target_source.matrix() == reference.T_target_source.matrix()) << backend << " alpha " << alpha;
        EXPECT_TRUE(r.information == reference.information) << backend << " alpha " << alpha;
      } else {
        EXPECT_LT(translationError(T_true, r.T_target_source), 5e-3) << backend << " alpha " << alpha;
        EXPECT_LT(rotationErrorDeg(T_true, r.T_target_source), 0.5) << backend << " alpha " << alpha;
      }
    }
  }
}

// A keyframe serves many registrations: the cached search structure must give what a fresh build gives, bit for
// bit, and be rebuilt when the target or the options that shape it change.
TEST(Registration, TargetCacheGivesTheFreshBuildsResultAndRebuildsWhenItMustNot) {
  std::mt19937 rng(15);
  const RegistrationCloud target = cornerCloud(3000, 5);
  RegistrationOptions o;
  o.alpha = 0.5f;
  o.max_distance = 0.2f;
  o.search = "rbc-approx";
  RegistrationTargetCache cache;
  const auto same = [](const RegistrationResult& a, const RegistrationResult& b) {
    return a.valid == b.valid && a.iterations == b.iterations && a.inliers == b.inliers &&
           a.T_target_source.matrix() == b.T_target_source.matrix() && a.information == b.information;
  };
  for (int frame = 0; frame < 3; ++frame) {
    const Eigen::Isometry3d T_true = randomMotion(rng, 2.0 * kDeg, 0.02);
    const RegistrationCloud source = transformed(target, T_true.inverse(), 0.001, 20 + frame);
    const RegistrationResult fresh = registerClouds(source, target, Eigen::Isometry3d::Identity(), o);
    const RegistrationResult cached = registerClouds(source, target, Eigen::Isometry3d::Identity(), o, &cache);
    ASSERT_TRUE(fresh.valid) << fresh.failure;
    EXPECT_TRUE(same(fresh, cached)) << "frame " << frame;
    EXPECT_EQ(cache.builds(), 1) << "one build serves every frame";
    if (frame > 0) EXPECT_EQ(cached.construction_ms, 0.0) << "taken from the cache";
  }
  const RegistrationCloud source = transformed(target, randomMotion(rng, 1.0 * kDeg, 0.01), 0.001, 30);
  // Options that shape the structure: the colour weight (another 6-D space), the dimension, the backend.
  for (const float alpha : {0.3f, 0.0f}) {
    RegistrationOptions other = o;
    other.alpha = alpha;
    const int before = cache.builds();
    EXPECT_TRUE(same(registerClouds(source, target, Eigen::Isometry3d::Identity(), other),
                     registerClouds(source, target, Eigen::Isometry3d::Identity(), other, &cache)))
        << "alpha " << alpha;
    EXPECT_EQ(cache.builds(), before + 1) << "alpha " << alpha;
  }
  RegistrationOptions kd = o;
  kd.search = "kdtree";
  registerClouds(source, target, Eigen::Isometry3d::Identity(), kd, &cache);
  EXPECT_EQ(cache.builds(), 4);
  // Another target cloud, even with the same size, is never served from the cache.
  const RegistrationCloud moved_target = transformed(target, randomMotion(rng, 5.0 * kDeg, 0.05));
  EXPECT_TRUE(same(registerClouds(source, moved_target, Eigen::Isometry3d::Identity(), kd),
                   registerClouds(source, moved_target, Eigen::Isometry3d::Identity(), kd, &cache)));
  EXPECT_EQ(cache.builds(), 5);
  // A copy starts empty (copies never share a structure); clear() empties.
  const RegistrationTargetCache copy = cache;
  EXPECT_EQ(copy.builds(), 0);
  cache.clear();
  EXPECT_EQ(cache.builds(), 0);
}

TEST(Registration, ForwardAndInverseAreConsistent) {
  std::mt19937 rng(15);
  const RegistrationCloud a = cornerCloud(3000, 5);
  const Eigen::Isometry3d T_ba = randomMotion(rng, 3.0 * kDeg, 0.02);
  const RegistrationCloud b = transformed(a, T_ba, 0.002);
  for (RegistrationMetric metric : {RegistrationMetric::PointToPoint, RegistrationMetric::PointToPlane,
                                    RegistrationMetric::Generalized, RegistrationMetric::Nicp}) {
    RegistrationOptions o;
    o.metric = metric;
    o.solver = metric == RegistrationMetric::PointToPoint ? RegistrationSolver::Horn : RegistrationSolver::GaussNewton;
    o.max_iterations = 60;
    o.max_distance = 0.2f;
    const RegistrationResult forward = registerClouds(a, b, Eigen::Isometry3d::Identity(), o);
    const RegistrationResult inverse = registerClouds(b, a, Eigen::Isometry3d::Identity(), o);
    ASSERT_TRUE(forward.valid && inverse.valid) << forward.failure << inverse.failure;
    const Eigen::Isometry3d loop = forward.T_target_source * inverse.T_target_source;
    EXPECT_LT(loop.translation().norm(), 5e-4) << toString(metric);
    EXPECT_LT(so3::angle(loop.linear()) / kDeg, 0.05) << toString(metric);
  }
}

// ---- Degenerate input.

TEST(Registration, SinglePlaneIsDegenerateForPointToPlane) {
  std::mt19937 rng(16);
  std::uniform_real_distribution<float> u(-0.5f, 0.5f);
  RegistrationCloud plane;
  for (int i = 0; i < 500; ++i) {
    Landmarks& l = plane.landmarks;
    l.x.push_back(u(rng));
    l.y.push_back(u(rng));
    l.z.push_back(1.5f);
    l.r.push_back(1.0f / 3);
    l.g.push_back(1.0f / 3);
    l.b.push_back(1.0f / 3);
    l.u.push_back(0);
    l.v.push_back(0);
    plane.normals.emplace_back(0.0f, 0.0f, -1.0f);
  }
  Vector6d xi;
  xi << 0.01, 0.0, 0.005, 0.0, 0.0, 0.01;
  const RegistrationCloud target = transformed(plane, se3::exp(xi));
  for (RegistrationSolver solver : {RegistrationSolver::GaussNewton, RegistrationSolver::LevenbergMarquardt}) {
    RegistrationOptions o;
    o.metric = RegistrationMetric::PointToPlane;
    o.solver = solver;
    const RegistrationResult r = registerClouds(plane, target, Eigen::Isometry3d::Identity(), o);
    EXPECT_FALSE(r.valid) << toString(solver);
    EXPECT_NE(r.failure.find("degenerate"), std::string::npos) << r.failure;
    EXPECT_TRUE(r.T_target_source.matrix().allFinite());
    EXPECT_TRUE(se3::isValid(r.T_target_source));
  }
  // GICP keeps epsilon of in-plane information (Segal et al.'s regularised covariances), so it is not rank-deficient
  // on a plane, but its information shows the three sliding directions as ~epsilon-weak.
  RegistrationOptions o;
  o.metric = RegistrationMetric::Generalized;
  const RegistrationResult r = registerClouds(plane, target, Eigen::Isometry3d::Identity(), o);
  EXPECT_TRUE(se3::isValid(r.T_target_source));
  const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(r.information);
  EXPECT_LT(eig.eigenvalues()[0], 1e-2 * eig.eigenvalues()[5]);
}

TEST(Registration, TooFewPointsOrMissingNormalsAreInvalid) {
  const RegistrationCloud full = cornerCloud(200, 6);
  RegistrationCloud few = full;
  for (auto* v : {&few.landmarks.x, &few.landmarks.y, &few.landmarks.z, &few.landmarks.r, &few.landmarks.g,
                  &few.landmarks.b})
    v->resize(5);
  few.landmarks.u.resize(5);
  few.landmarks.v.resize(5);
  few.normals.resize(5);
  for (RegistrationSolver solver : {RegistrationSolver::Horn, RegistrationSolver::GaussNewton}) {
    RegistrationOptions o;
    o.metric = RegistrationMetric::PointToPoint;
    o.solver = solver;
    const RegistrationResult r = registerClouds(few, full, Eigen::Isometry3d::Identity(), o);
    EXPECT_FALSE(r.valid);
    EXPECT_NE(r.failure.find("too few"), std::string::npos) << r.failure;
    EXPECT_TRUE(r.T_target_source.matrix().allFinite());
  }
  // No correspondences at all: target far away beyond d_max.
  Eigen::Isometry3d far = Eigen::Isometry3d::Identity();
  far.translation() = Eigen::Vector3d(5, 0, 0);
  const RegistrationResult none = registerClouds(full, transformed(full, far), Eigen::Isometry3d::Identity(), {});
  EXPECT_FALSE(none.valid);
  EXPECT_NE(none.failure.find("correspondences"), std::string::npos) << none.failure;
  EXPECT_TRUE(none.T_target_source.isApprox(Eigen::Isometry3d::Identity()));
  // Point-to-plane without target normals.
  RegistrationCloud bare = makeRegistrationCloud(full.landmarks);
  const RegistrationResult no_normals = registerClouds(full, bare, Eigen::Isometry3d::Identity(), {});
  EXPECT_FALSE(no_normals.valid);
  EXPECT_NE(no_normals.failure.find("normal"), std::string::npos) << no_normals.failure;
}

TEST(Registration, InvalidOptionsAreErrors) {
  const RegistrationCloud c = cornerCloud(100, 7);
  RegistrationOptions o;
  o.search = "octree";
  EXPECT_NE(test::errorOf([&] { registerClouds(c, c, Eigen::Isometry3d::Identity(), o); }).find("octree"),
            std::string::npos);
  o = {};
  o.solver = RegistrationSolver::Horn;  // with point-to-plane
  EXPECT_NE(test::errorOf([&] { validate(o); }).find("horn"), std::string::npos);
  o = {};
  o.alpha = 1.5f;
  EXPECT_NE(test::errorOf([&] { validate(o); }).find("alpha"), std::string::npos);
  EXPECT_NE(test::errorOf([] { parseRegistrationMetric("plane"); }).find("plane"), std::string::npos);
  EXPECT_EQ(parseRegistrationSolver("levenberg-marquardt"), RegistrationSolver::LevenbergMarquardt);
  EXPECT_EQ(parseRobustKernel("tukey"), RobustKernel::Tukey);
}

TEST(Registration, CloudFromNormalMapDropsLandmarksWithoutNormal) {
  NormalMap normals(4, 3, Eigen::Vector3f::Zero());
  normals(1, 1) = Eigen::Vector3f(0, 0, -1);
  normals(3, 2) = Eigen::Vector3f(0, 0.6f, -0.8f);
  Landmarks l;
  for (auto [u, v] : {std::pair{1, 1}, std::pair{2, 1}, std::pair{3, 2}, std::pair{9, 9}}) {
    l.x.push_back(float(u));
    l.y.push_back(float(v));
    l.z.push_back(1.0f);
    l.r.push_back(0.2f);
    l.g.push_back(0.3f);
    l.b.push_back(0.5f);
    l.u.push_back(u);
    l.v.push_back(v);
  }
  const RegistrationCloud c = makeRegistrationCloud(l, normals);
  ASSERT_EQ(c.size(), 2u);
  ASSERT_EQ(c.normals.size(), 2u);
  EXPECT_EQ(c.landmarks.u[0], 1);
  EXPECT_EQ(c.landmarks.u[1], 3);
  EXPECT_FLOAT_EQ(c.normals[1].y(), 0.6f);
  EXPECT_FLOAT_EQ(c.landmarks.b[1], 0.5f);
}

// ---- A real pair of fr1/xyz against ground truth.

TEST(Registration, RealTumPairAgainstGroundTruth) {
  RGBDSLAM_REQUIRE_DATA(folder, "tum_fr1_xyz_pair");
  const TumDataset dataset(folder);
  ASSERT_EQ(dataset.size(), 2u);
  ASSERT_TRUE(dataset.groundTruth().has_value());
  const SensorConfig& sensor = dataset.sensor();
  const PinholeCamera camera = sensor.camera.ideal();
  const UndistortMap map = makeUndistortMap(sensor.camera);
  RegistrationCloud clouds[2];
  double timestamps[2];
  for (int i = 0; i < 2; ++i) {
    RgbdFrame frame = dataset.load(i);
    timestamps[i] = frame.timestamp;
    frame.depth = undistortDepth(frame.depth, map);
    frame.colour = undistortColour(frame.colour, map);
    const FramePyramid pyramid = buildFramePyramid(frame.depth, camera, {});
    LandmarkOptions lo;
    lo.count = 8192;
    lo.seed = 1 + i;
    clouds[i] = makeRegistrationCloud(extractLandmarks(frame.depth, frame.colour, camera, lo),
                                      pyramid.levels[0].normals);
    ASSERT_GT(clouds[i].size(), 6000u);
  }
  Eigen::Isometry3d T_w0, T_w1;
  ASSERT_TRUE(interpolatePose(*dataset.groundTruth(), timestamps[0], T_w0));
  ASSERT_TRUE(interpolatePose(*dataset.groundTruth(), timestamps[1], T_w1));
  const Eigen::Isometry3d T_01_gt = T_w0.inverse() * T_w1;

  struct Case {
    RegistrationMetric metric;
    RegistrationSolver solver;
    float alpha;
    double max_translation_error, max_rotation_error_deg;
  };
  // 0.1 s of fr1/xyz (3.7 cm, 2.2 deg of motion), 8192 landmarks, k-d tree, Huber 1 cm. Measured here:
  // point-to-point/Horn 3.9 mm 0.97 deg; point-to-plane GN and LM 2.5 mm 1.00 deg; GICP 3.0 mm 1.03 deg;
  // NICP 2.5 mm 1.00 deg; photogeometric (alpha 0.8) point-to-plane 2.7 mm 0.99 deg. The projective tracker
  // reaches 2.1 mm 1.0 deg on this pair (test_projective_icp): the ~1 deg common to every method may be
  // ground-truth timing. Bounds: those numbers plus a margin.
  const Case cases[] = {
      {RegistrationMetric::PointToPoint, RegistrationSolver::Horn, 0.0f, 0.008, 1.3},
      {RegistrationMetric::PointToPlane, RegistrationSolver::GaussNewton, 0.0f, 0.005, 1.2},
      {RegistrationMetric::PointToPlane, RegistrationSolver::LevenbergMarquardt, 0.0f, 0.005, 1.2},
      {RegistrationMetric::Generalized, RegistrationSolver::GaussNewton, 0.0f, 0.005, 1.2},
      {RegistrationMetric::Nicp, RegistrationSolver::GaussNewton, 0.0f, 0.005, 1.2},
      {RegistrationMetric::PointToPlane, RegistrationSolver::GaussNewton, 0.8f, 0.005, 1.2},
  };
  for (const Case& c : cases) {
    RegistrationOptions o;
    o.metric = c.metric;
    o.solver = c.solver;
    o.alpha = c.alpha;
    o.max_distance = 0.1f;
    o.kernel = RobustKernel::Huber;
    o.kernel_scale = 0.01;
    o.max_normal_angle = c.metric == RegistrationMetric::PointToPoint ? 0.0f : float(30 * kDeg);
    const RegistrationResult r = registerClouds(clouds[1], clouds[0], Eigen::Isometry3d::Identity(), o);
    const std::string label = toString(c.metric) + "/" + toString(c.solver) + "/alpha " + std::to_string(c.alpha);
    ASSERT_TRUE(r.valid) << label << ": " << r.failure;
    const double et = translationError(T_01_gt, r.T_target_source);
    const double er = rotationErrorDeg(T_01_gt, r.T_target_source);
    std::printf("[ registration ] %-45s error %.2f mm %.3f deg, %d iterations, inliers %.2f, rmse %.2f mm, "
                "build %.2f ms, total %.1f ms\n",
                label.c_str(), et * 1e3, er, r.iterations, r.inlier_ratio, r.rmse * 1e3, r.construction_ms, r.total_ms);
    EXPECT_LT(et, c.max_translation_error) << label << " gt motion " << T_01_gt.translation().norm() << " m";
    EXPECT_LT(er, c.max_rotation_error_deg) << label;
    EXPECT_GT(r.inlier_ratio, 0.5) << label;
  }
}

}  // namespace
}  // namespace rgbdslam
