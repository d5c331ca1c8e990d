#include "rgbdslam/core/se3.h"

#include <Eigen/SVD>
#include <cmath>

namespace rgbdslam {
namespace so3 {

Eigen::Matrix3d hat(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

Eigen::Vector3d vee(const Eigen::Matrix3d& m) { return {m(2, 1), m(0, 2), m(1, 0)}; }

Eigen::Matrix3d exp(const Eigen::Vector3d& phi) {
  const double theta2 = phi.squaredNorm();
  const Eigen::Matrix3d K = hat(phi);
  double a, b;  // R = I + a K + b K^2
  if (theta2 < 1e-10) {
    a = 1.0 - theta2 / 6.0;
    b = 0.5 - theta2 / 24.0;
  } else {
    const double theta = std::sqrt(theta2);
    a = std::sin(theta) / theta;
    b = (1.0 - std::cos(theta)) / theta2;
  }
  return Eigen::Matrix3d::Identity() + a * K + b * K * K;
}

double angle(const Eigen::Matrix3d& R) {
  // atan2 of (|sin|, cos) is well conditioned everywhere, unlike acos of the trace.
  const double c = 0.5 * (R.trace() - 1.0);
  const double s = 0.5 * vee(R - R.transpose()).norm();
  return std::atan2(s, c);
}

Eigen::Vector3d log(const Eigen::Matrix3d& R) {
  const double theta = angle(R);
  const Eigen::Vector3d w = 0.5 * vee(R - R.transpose());  // sin(theta) * axis
  if (theta < 1e-5) return w * (1.0 + theta * theta / 6.0);
  if (theta < M_PI - 1e-3) return w * (theta / std::sin(theta));
  // Near pi the antisymmetric part vanishes: the symmetric part is cos(theta) I + (1 - cos(theta)) a a^T,
  // so a a^T is recovered exactly; take the column of its largest diagonal for stability.
  const double c = std::cos(theta);
  const Eigen::Matrix3d aaT = (0.5 * (R + R.transpose()) - c * Eigen::Matrix3d::Identity()) / (1.0 - c);
  int k;
  aaT.diagonal().maxCoeff(&k);
  Eigen::Vector3d axis = aaT.col(k) / std::sqrt(std::max(aaT(k, k), 1e-300));
  axis.normalize();
  if (axis.dot(w) < 0.0) axis = -axis;  // the small sin(theta) part still carries the sign
  return axis * theta;
}

Eigen::Matrix3d leftJacobian(const Eigen::Vector3d& phi) {
  const double theta2 = phi.squaredNorm();
  const Eigen::Matrix3d K = hat(phi);
  double a, b;  // J = I + a K + b K^2
  if (theta2 < 1e-8) {
    a = 0.5 - theta2 / 24.0;
    b = 1.0 / 6.0 - theta2 / 120.0;
  } else {
    const double theta = std::sqrt(theta2);
    a = (1.0 - std::cos(theta)) / theta2;
    b = (theta - std::sin(theta)) / (theta2 * theta);
  }
  return Eigen::Matrix3d::Identity() + a * K + b * K * K;
}

Eigen::Matrix3d leftJacobianInverse(const Eigen::Vector3d& phi) {
  const double theta2 = phi.squaredNorm();
  const Eigen::Matrix3d K = hat(phi);
  double b;  // J^-1 = I - K/2 + b K^2
  if (theta2 < 1e-8) {
    b = 1.0 / 12.0 + theta2 / 720.0;
  } else {
    const double theta = std::sqrt(theta2);
    b = (1.0 - theta * std::sin(theta) / (2.0 * (1.0 - std::cos(theta)))) / theta2;
  }
  return Eigen::Matrix3d::Identity() - 0.5 * K + b * K * K;
}

Eigen::Matrix3d rightJacobian(const Eigen::Vector3d& phi) { return leftJacobian(-phi); }
Eigen::Matrix3d rightJacobianInverse(const Eigen::Vector3d& phi) { return leftJacobianInverse(-phi); }

Eigen::Matrix3d orthonormalize(const Eigen::Matrix3d& M) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
  if (R.determinant() < 0.0) {
    Eigen::Matrix3d U = svd.matrixU();
    U.col(2) = -U.col(2);
    R = U * svd.matrixV().transpose();
  }
  return R;
}

}  // namespace so3

namespace se3 {

Eigen::Isometry3d exp(const Vector6d& xi) {
  const Eigen::Vector3d rho = xi.head<3>();
  const Eigen::Vector3d phi = xi.tail<3>();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = so3::exp(phi);
  T.translation() = so3::leftJacobian(phi) * rho;
  return T;
}

Vector6d log(const Eigen::Isometry3d& T) {
  const Eigen::Vector3d phi = so3::log(T.linear());
  Vector6d xi;
  xi.head<3>() = so3::leftJacobianInverse(phi) * T.translation();
  xi.tail<3>() = phi;
  return xi;
}

Matrix6d adjoint(const Eigen::Isometry3d& T) {
  const Eigen::Matrix3d R = T.linear();
  Matrix6d A = Matrix6d::Zero();
  A.topLeftCorner<3, 3>() = R;
  A.topRightCorner<3, 3>() = so3::hat(T.translation()) * R;
  A.bottomRightCorner<3, 3>() = R;
  return A;
}

Matrix36d pointJacobian(const Eigen::Vector3d& p) {
  Matrix36d J;
  J.leftCols<3>().setIdentity();
  J.rightCols<3>() = -so3::hat(p);
  return J;
}

Eigen::Isometry3d interpolate(const Eigen::Isometry3d& T0, const Eigen::Isometry3d& T1, double s) {
  return T0 * exp(s * log(T0.inverse() * T1));
}

Eigen::Isometry3d fromTranslationQuaternion(const Eigen::Vector3d& t, const Eigen::Quaterniond& q) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = q.normalized().toRotationMatrix();
  T.translation() = t;
  return T;
}

Eigen::Isometry3d orthonormalize(const Eigen::Isometry3d& T) {
  Eigen::Isometry3d out = T;
  out.linear() = so3::orthonormalize(T.linear());
  return out;
}

bool isValid(const Eigen::Isometry3d& T, double tol) {
  if (!T.matrix().allFinite()) return false;
  const Eigen::Matrix3d R = T.linear();
  return (R * R.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < tol && R.determinant() > 0.0;
}

bool beyond(const Eigen::Isometry3d& motion, double max_translation, double max_rotation_deg, double* t_m,
            double* r_deg) {
  const double t = motion.translation().norm(), deg = so3::angle(motion.linear()) * 180.0 / M_PI;
  if (t_m) *t_m = t;
  if (r_deg) *r_deg = deg;
  return (max_rotation_deg > 0.0 && deg > max_rotation_deg) || (max_translation > 0.0 && t > max_translation);
}

}  // namespace se3
}  // namespace rgbdslam
