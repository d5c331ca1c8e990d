// SO(3)/SE(3): exp/log round trips, and every analytic Jacobian against central differences.
#include <gtest/gtest.h>

#include <random>

#include "rgbdslam/core/se3.h"

using namespace rgbdslam;

namespace {

std::mt19937 rng(42);

Eigen::Vector3d randomVector(double scale) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Eigen::Vector3d(n(rng), n(rng), n(rng)) * scale;
}

Vector6d randomTwist(double t_scale, double r_scale) {
  Vector6d xi;
  xi << randomVector(t_scale), randomVector(r_scale);
  return xi;
}

// Central-difference Jacobian of f: R^n -> R^m at 0.
template <int M, int N, class F>
Eigen::Matrix<double, M, N> numericJacobian(F f, double h = 1e-6) {
  Eigen::Matrix<double, M, N> J;
  for (int k = 0; k < N; ++k) {
    Eigen::Matrix<double, N, 1> d = Eigen::Matrix<double, N, 1>::Zero();
    d[k] = h;
    J.col(k) = (f(d) - f(-d)) / (2 * h);
  }
  return J;
}

}  // namespace

TEST(So3, ExpLogRoundTrip) {
  for (double scale : {1e-9, 1e-4, 0.1, 1.0, 2.5}) {
    for (int i = 0; i < 50; ++i) {
      Eigen::Vector3d phi = randomVector(scale);
      if (phi.norm() > 3.1) phi *= 3.1 / phi.norm();
      const Eigen::Matrix3d R = so3::exp(phi);
      EXPECT_NEAR((R * R.transpose() - Eigen::Matrix3d::Identity()).norm(), 0.0, 1e-12);
      EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
      EXPECT_LT((so3::log(R) - phi).norm(), 1e-9 * std::max(1.0, phi.norm())) << phi.transpose();
    }
  }
}

TEST(So3, ExpMatchesEigenAngleAxis) {
  const Eigen::Vector3d phi(0.3, -0.7, 1.1);
  const Eigen::Matrix3d ref = Eigen::AngleAxisd(phi.norm(), phi.normalized()).toRotationMatrix();
  EXPECT_LT((so3::exp(phi) - ref).norm(), 1e-12);
}

TEST(So3, LogNearPi) {
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d axis = randomVector(1.0).normalized();
    for (double theta : {M_PI - 1e-2, M_PI - 1e-5, M_PI}) {
      const Eigen::Matrix3d R = Eigen::AngleAxisd(theta, axis).toRotationMatrix();
      const Eigen::Vector3d phi = so3::log(R);
      EXPECT_NEAR(phi.norm(), theta, 1e-6);
      EXPECT_LT((so3::exp(phi) - R).norm(), 1e-6);
    }
  }
}

TEST(So3, HatVee) {
  const Eigen::Vector3d a = randomVector(1), b = randomVector(1);
  EXPECT_LT((so3::hat(a) * b - a.cross(b)).norm(), 1e-15);
  EXPECT_LT((so3::vee(so3::hat(a)) - a).norm(), 1e-15);
}

TEST(So3, LeftJacobianMatchesNumeric) {
  // exp(phi + d) = exp(J_l(phi) d) exp(phi)  =>  J_l = d log(exp(phi + d) exp(phi)^T) / dd.
  for (double scale : {1e-6, 0.3, 1.5}) {
    const Eigen::Vector3d phi = randomVector(scale);
    const Eigen::Matrix3d R = so3::exp(phi);
    auto f = [&](const Eigen::Vector3d& d) { return so3::log(so3::exp(phi + d) * R.transpose()); };
    EXPECT_LT((numericJacobian<3, 3>(f) - so3::leftJacobian(phi)).norm(), 1e-7);
    EXPECT_LT((so3::leftJacobianInverse(phi) * so3::leftJacobian(phi) - Eigen::Matrix3d::Identity()).norm(), 1e-9);
  }
}

TEST(So3, RightJacobianMatchesNumeric) {
  for (double scale : {1e-6, 0.3, 1.5}) {
    const Eigen::Vector3d phi = randomVector(scale);
    const Eigen::Matrix3d R = so3::exp(phi);
    auto f = [&](const Eigen::Vector3d& d) { return so3::log(R.transpose() * so3::exp(phi + d)); };
    EXPECT_LT((numericJacobian<3, 3>(f) - so3::rightJacobian(phi)).norm(), 1e-7);
    // The inverse maps a right perturbation to the change of the log: log(exp(phi) exp(d)) ~= phi + J_r^-1 d.
    auto g = [&](const Eigen::Vector3d& d) { return so3::log(R * so3::exp(d)); };
    EXPECT_LT((numericJacobian<3, 3>(g) - so3::rightJacobianInverse(phi)).norm(), 1e-6);
  }
}

TEST(Se3, ExpLogRoundTrip) {
  for (int i = 0; i < 100; ++i) {
    const Vector6d xi = randomTwist(1.0, 0.8);
    const Eigen::Isometry3d T = se3::exp(xi);
    EXPECT_TRUE(se3::isValid(T));
    EXPECT_LT((se3::log(T) - xi).norm(), 1e-9);
  }
  EXPECT_LT(se3::log(Eigen::Isometry3d::Identity()).norm(), 1e-15);
}

TEST(Se3, ExpOfPureTranslationAndRotation) {
  Vector6d xi = Vector6d::Zero();
  xi.head<3>() << 1, 2, 3;
  EXPECT_LT((se3::exp(xi).translation() - Eigen::Vector3d(1, 2, 3)).norm(), 1e-15);
  xi.setZero();
  xi.tail<3>() << 0, 0, M_PI / 2;
  EXPECT_LT((se3::exp(xi) * Eigen::Vector3d(1, 0, 0) - Eigen::Vector3d(0, 1, 0)).norm(), 1e-12);
}

TEST(Se3, PointJacobianMatchesNumeric) {
  const Eigen::Isometry3d T = se3::exp(randomTwist(0.5, 0.5));
  const Eigen::Vector3d p = randomVector(2.0);
  const Eigen::Vector3d Tp = T * p;
  auto f = [&](const Vector6d& d) -> Eigen::Vector3d { return (se3::exp(d) * T) * p; };
  EXPECT_LT((numericJacobian<3, 6>(f) - se3::pointJacobian(Tp)).norm(), 1e-7);
}

TEST(Se3, AdjointMatchesConjugation) {
  const Eigen::Isometry3d T = se3::exp(randomTwist(1.0, 1.0));
  const Vector6d xi = randomTwist(0.3, 0.3);
  const Eigen::Isometry3d lhs = se3::exp(se3::adjoint(T) * xi);
  const Eigen::Isometry3d rhs = T * se3::exp(xi) * T.inverse();
  EXPECT_LT((lhs.matrix() - rhs.matrix()).norm(), 1e-10);
  // Ad as a Jacobian: d log(T exp(d) T^-1) / dd = Ad_T.
  auto f = [&](const Vector6d& d) { return se3::log(T * se3::exp(d) * T.inverse()); };
  EXPECT_LT((numericJacobian<6, 6>(f) - se3::adjoint(T)).norm(), 1e-6);
}

TEST(Se3, Composition) {
  const Eigen::Isometry3d A = se3::exp(randomTwist(1, 1)), B = se3::exp(randomTwist(1, 1));
  const Eigen::Vector3d p = randomVector(1);
  EXPECT_LT(((A * B) * p - A * (B * p)).norm(), 1e-12);
  EXPECT_LT(((A * A.inverse()).matrix() - Eigen::Matrix4d::Identity()).norm(), 1e-12);
}

TEST(Se3, Interpolate) {
  const Eigen::Isometry3d T0 = se3::exp(randomTwist(1, 1)), T1 = se3::exp(randomTwist(1, 1));
  EXPECT_LT((se3::interpolate(T0, T1, 0.0).matrix() - T0.matrix()).norm(), 1e-10);
  EXPECT_LT((se3::interpolate(T0, T1, 1.0).matrix() - T1.matrix()).norm(), 1e-10);
  // The midpoint is equidistant from both ends on the group.
  const Eigen::Isometry3d M = se3::interpolate(T0, T1, 0.5);
  EXPECT_NEAR(se3::log(T0.inverse() * M).norm(), se3::log(M.inverse() * T1).norm(), 1e-9);
}

TEST(Se3, ValidityAndOrthonormalize) {
  Eigen::Isometry3d T = se3::exp(randomTwist(1, 1));
  T.linear() *= 1.001;
  EXPECT_FALSE(se3::isValid(T));
  EXPECT_TRUE(se3::isValid(se3::orthonormalize(T)));
  T(0, 3) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(se3::isValid(T));
}
