#pragma once
// SO(3)/SE(3) on Eigen. Conventions (used everywhere in rgbdslam):
//  - Poses are Eigen::Isometry3d named T_a_b: they map coordinates in frame b to frame a.
//  - A twist xi = (rho, phi) has the translational part first, then the rotation vector.
//  - Perturbations are on the left: T' = exp(delta) * T.
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace rgbdslam {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Matrix36d = Eigen::Matrix<double, 3, 6>;

namespace so3 {

/// Skew-symmetric matrix: hat(a) * b == a.cross(b).
Eigen::Matrix3d hat(const Eigen::Vector3d& v);
Eigen::Vector3d vee(const Eigen::Matrix3d& m);
/// Rodrigues' formula, accurate near zero.
Eigen::Matrix3d exp(const Eigen::Vector3d& phi);
/// Rotation vector of R, angle in [0, pi]; accurate near 0 and near pi.
Eigen::Vector3d log(const Eigen::Matrix3d& R);
/// Left Jacobian J_l(phi): exp(phi + d) ~= exp(J_l d) exp(phi).
Eigen::Matrix3d leftJacobian(const Eigen::Vector3d& phi);
Eigen::Matrix3d leftJacobianInverse(const Eigen::Vector3d& phi);
/// Right Jacobian J_r(phi) = J_l(-phi): exp(phi + d) ~= exp(phi) exp(J_r d).
Eigen::Matrix3d rightJacobian(const Eigen::Vector3d& phi);
Eigen::Matrix3d rightJacobianInverse(const Eigen::Vector3d& phi);
/// Rotation angle of R in radians, robust to round-off.
double angle(const Eigen::Matrix3d& R);
/// Nearest rotation matrix (SVD), for re-orthonormalising accumulated products.
Eigen::Matrix3d orthonormalize(const Eigen::Matrix3d& M);

}  // namespace so3

namespace se3 {

Eigen::Isometry3d exp(const Vector6d& xi);
Vector6d log(const Eigen::Isometry3d& T);
/// Adjoint: exp(Ad_T xi) = T exp(xi) T^-1, for xi = (rho, phi).
Matrix6d adjoint(const Eigen::Isometry3d& T);
/// d(exp(delta) * p) / d delta at delta = 0, for a point p already expressed in the output frame: [I, -hat(p)].
Matrix36d pointJacobian(const Eigen::Vector3d& p);
/// Geodesic interpolation T0 * exp(s * log(T0^-1 T1)); s = 0 gives T0, s = 1 gives T1.
Eigen::Isometry3d interpolate(const Eigen::Isometry3d& T0, const Eigen::Isometry3d& T1, double s);
/// Builds a pose from translation and unit quaternion (normalised here).
Eigen::Isometry3d fromTranslationQuaternion(const Eigen::Vector3d& t, const Eigen::Quaterniond& q);
/// Re-orthonormalises the rotation block.
Eigen::Isometry3d orthonormalize(const Eigen::Isometry3d& T);
/// True when every entry is finite and the rotation block is orthonormal to tol.
bool isValid(const Eigen::Isometry3d& T, double tol = 1e-6);
/// True when `motion` moves more than max_translation (m) or turns more than max_rotation_deg (0 = no limit);
/// its translation (m) and angle (deg) go to t_m / r_deg when given.
bool beyond(const Eigen::Isometry3d& motion, double max_translation, double max_rotation_deg, double* t_m = nullptr,
            double* r_deg = nullptr);

}  // namespace se3
}  // namespace rgbdslam
