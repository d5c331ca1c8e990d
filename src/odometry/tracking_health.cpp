#include "rgbdslam/odometry/tracking_health.h"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>

#include "rgbdslam/core/error.h"

namespace rgbdslam {

void validate(const HealthOptions& o) {
  for (auto [name, v] : {std::pair{"min_inlier_ratio", o.min_inlier_ratio}, {"max_rmse", o.max_rmse},
                         {"max_translation_std", o.max_translation_std},
                         {"max_rotation_std_deg", o.max_rotation_std_deg},
                         {"max_velocity_change", o.max_velocity_change},
                         {"max_angular_velocity_change_deg", o.max_angular_velocity_change_deg}})
    if (!(v >= 0.0) || !std::isfinite(v)) fail("health.{} must be finite and >= 0 (got {})", name, v);
}

HealthReport checkTrackingHealth(const TrackingResult& r, const Eigen::Isometry3d* T_world_predicted, double dt,
                                 const HealthOptions& o) {
  HealthReport h;
  auto flag = [&h](std::string why) {
    if (h.healthy) h.reason = std::move(why);
    h.healthy = false;
  };
  if (!r.tracked) flag(r.message.empty() ? "registration failed" : r.message);
  if (!r.T_world_cam.matrix().allFinite()) flag("non-finite pose");
  if (r.inlier_ratio < o.min_inlier_ratio)
    flag(fmt::format("inlier ratio {:.3f} < {:.3f}", r.inlier_ratio, o.min_inlier_ratio));
  if (r.rmse > o.max_rmse) flag(fmt::format("residual {:.4f} m > {:.4f} m", r.rmse, o.max_rmse));
  if (!r.information.isZero(0.0)) {
    const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(0.5 * (r.information + r.information.transpose()));
    const Vector6d lambda = eig.eigenvalues();
    if (!(lambda(0) > 1e-12 * std::max(lambda(5), 1e-300))) {
      h.translation_std = h.rotation_std_deg = std::numeric_limits<double>::infinity();
      flag("degenerate system (information matrix not positive definite)");
    } else {
      const Matrix6d covariance = eig.eigenvectors() * lambda.cwiseInverse().asDiagonal() * eig.eigenvectors().transpose();
      h.translation_std = std::sqrt(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(covariance.topLeftCorner<3, 3>())
                                        .eigenvalues()(2));
      h.rotation_std_deg = std::sqrt(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(
                                         covariance.bottomRightCorner<3, 3>()).eigenvalues()(2)) * 180.0 / M_PI;
      if (h.translation_std > o.max_translation_std)
        flag(fmt::format("degenerate system: translation std {:.4f} m > {:.4f} m", h.translation_std,
                         o.max_translation_std));
      else if (h.rotation_std_deg > o.max_rotation_std_deg)
        flag(fmt::format("degenerate system: rotation std {:.3f} deg > {:.3f} deg", h.rotation_std_deg,
                         o.max_rotation_std_deg));
    }
  }
  if (T_world_predicted && r.T_world_cam.matrix().allFinite()) {
    const Eigen::Isometry3d deviation = T_world_predicted->inverse() * r.T_world_cam;
    const double interval = std::max(dt, 1e-3);
    h.velocity_change = deviation.translation().norm() / interval;
    h.angular_velocity_change_deg = so3::angle(deviation.linear()) * 180.0 / M_PI / interval;
    if (h.velocity_change > o.max_velocity_change)
      flag(fmt::format("velocity jump {:.2f} m/s > {:.2f} m/s against the motion model", h.velocity_change,
                       o.max_velocity_change));
    else if (h.angular_velocity_change_deg > o.max_angular_velocity_change_deg)
      flag(fmt::format("angular velocity jump {:.1f} deg/s > {:.1f} deg/s against the motion model",
                       h.angular_velocity_change_deg, o.max_angular_velocity_change_deg));
  }
  return h;
}

}  // namespace rgbdslam
