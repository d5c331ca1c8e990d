#include "rgbdslam/odometry/motion_model.h"

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"

namespace rgbdslam {

MotionModelKind parseMotionModel(const std::string& name) {
  if (name == "none") return MotionModelKind::None;
  if (name == "constant-velocity") return MotionModelKind::ConstantVelocity;
  if (name == "kalman") return MotionModelKind::Kalman;
  fail("unknown motion model '{}' (known: none, constant-velocity, kalman)", name);
}

std::string toString(MotionModelKind kind) {
  if (kind == MotionModelKind::Kalman) return "kalman";
  return kind == MotionModelKind::None ? "none" : "constant-velocity";
}

void MotionModel::update(double timestamp, const Eigen::Isometry3d& T_world_cam) {
  before_ = previous_;
  previous_ = last_;
  last_ = Sample{timestamp, T_world_cam};
  if (kind_ == MotionModelKind::Kalman) kalman_.update(timestamp, T_world_cam);
}

void MotionModel::relocalise(double timestamp, const Eigen::Isometry3d& T_world_cam) {
  if (kind_ == MotionModelKind::Kalman) kalman_.relocalise(timestamp, T_world_cam);
  if (last_ && last_->t == timestamp) {  // undo the failed frame's sample
    last_ = previous_;
    previous_ = before_;
  }
  before_.reset();
  if (last_ && previous_ && last_->t > previous_->t) {
    // Same relative motion and interval as before the failure, ending at the recovered pose.
    const Eigen::Isometry3d T_prev_last = previous_->T_world_cam.inverse() * last_->T_world_cam;
    previous_ = Sample{timestamp - (last_->t - previous_->t), T_world_cam * T_prev_last.inverse()};
  } else {
    previous_.reset();
  }
  last_ = Sample{timestamp, T_world_cam};
}

void MotionModel::correct(double timestamp, const Eigen::Isometry3d& T_world_cam) {
  if (kind_ == MotionModelKind::Kalman || !last_ || last_->t != timestamp) {
    relocalise(timestamp, T_world_cam);
    return;
  }
  last_->T_world_cam = T_world_cam;
}

Eigen::Isometry3d MotionModel::predict(double timestamp) const {
  if (!last_) return Eigen::Isometry3d::Identity();
  if (kind_ == MotionModelKind::Kalman) return kalman_.predict(timestamp);
  if (kind_ == MotionModelKind::None || !previous_) return last_->T_world_cam;
  const double dt_prev = last_->t - previous_->t;
  const double dt_next = timestamp - last_->t;
  if (!(dt_prev > 0.0) || !(dt_next >= 0.0)) return last_->T_world_cam;
  // Clamp the extrapolation so a long gap (dropped frames) cannot fling the guess far away.
  const double s = std::min(dt_next / dt_prev, 3.0);
  const Eigen::Isometry3d T_prev_last = previous_->T_world_cam.inverse() * last_->T_world_cam;
  return last_->T_world_cam * se3::exp(s * se3::log(T_prev_last));
}

}  // namespace rgbdslam
