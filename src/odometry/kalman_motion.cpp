#include "rgbdslam/odometry/kalman_motion.h"

#include <algorithm>
#include <cmath>

#include "rgbdslam/core/error.h"

namespace rgbdslam {

void validate(const KalmanOptions& o) {
  if (!(o.measurement_sigma_translation > 0.0))
    fail("kalman.measurement_sigma_translation must be > 0 (got {})", o.measurement_sigma_translation);
  if (!(o.measurement_sigma_rotation_deg > 0.0))
    fail("kalman.measurement_sigma_rotation_deg must be > 0 (got {})", o.measurement_sigma_rotation_deg);
  if (!(o.acceleration_sigma > 0.0)) fail("kalman.acceleration_sigma must be > 0 (got {})", o.acceleration_sigma);
  if (!(o.angular_acceleration_sigma_deg > 0.0))
    fail("kalman.angular_acceleration_sigma_deg must be > 0 (got {})", o.angular_acceleration_sigma_deg);
}

PoseVelocityKalman::PoseVelocityKalman(const KalmanOptions& options) : options_(options) { validate(options_); }

Matrix6d PoseVelocityKalman::measurementCovariance() const {
  const double st = options_.measurement_sigma_translation, sr = options_.measurement_sigma_rotation_deg * M_PI / 180;
  Vector6d d;
  d << st * st, st * st, st * st, sr * sr, sr * sr, sr * sr;
  return d.asDiagonal();
}

void PoseVelocityKalman::propagate(State& s, double timestamp) const {
  const double dt = timestamp - s.t;
  if (!(dt > 0.0)) return;
  const Vector6d step = s.velocity * dt;
  Matrix12d F = Matrix12d::Identity();
  F.block<6, 6>(0, 0) = se3::adjoint(se3::exp(-step));
  F.block<6, 6>(0, 6) = dt * Matrix6d::Identity();
  // Discrete white-noise acceleration per axis: [[dt^3/3, dt^2/2], [dt^2/2, dt]] * q.
  const double qa = options_.acceleration_sigma * options_.acceleration_sigma;
  const double sw = options_.angular_acceleration_sigma_deg * M_PI / 180;
  const double qw = sw * sw;
  Matrix12d Q = Matrix12d::Zero();
  for (int i = 0; i < 6; ++i) {
    const double q = i < 3 ? qa : qw;
    Q(i, i) = q * dt * dt * dt / 3;
    Q(i, i + 6) = Q(i + 6, i) = q * dt * dt / 2;
    Q(i + 6, i + 6) = q * dt;
  }
  s.T = se3::orthonormalize(s.T * se3::exp(step));
  s.P = F * s.P * F.transpose() + Q;
  s.t = timestamp;
}

void PoseVelocityKalman::update(double timestamp, const Eigen::Isometry3d& T_world_cam) {
  before_last_update_ = state_;
  if (!state_) {
    State s;
    s.t = timestamp;
    s.T = T_world_cam;
    s.P.setZero();
    s.P.block<6, 6>(0, 0) = measurementCovariance();
    s.P.block<6, 6>(6, 6) = 1e4 * Matrix6d::Identity();  // velocity unknown
    s.measurements = 1;
    state_ = s;
    return;
  }
  State& s = *state_;
  const double dt = timestamp - s.t;
  if (!(dt > 0.0)) {  // same or earlier stamp: nothing to propagate, take the pose as is
    s.T = T_world_cam;
    return;
  }
  if (s.measurements == 1) {
    // Velocity by finite difference; its covariance is that of the difference of two measurements / dt^2.
    s.velocity = se3::log(s.T.inverse() * T_world_cam) / dt;
    s.T = T_world_cam;
    s.t = timestamp;
    const Matrix6d R = measurementCovariance();
    s.P.setZero();
    s.P.block<6, 6>(0, 0) = R;
    s.P.block<6, 6>(0, 6) = s.P.block<6, 6>(6, 0) = R / dt;
    s.P.block<6, 6>(6, 6) = 2.0 * R / (dt * dt);
    s.measurements = 2;
    s.interval = dt;
    return;
  }
  propagate(s, timestamp);
  const Vector6d innovation = se3::log(s.T.inverse() * T_world_cam);
  const Matrix6d S = s.P.block<6, 6>(0, 0) + measurementCovariance();
  const Eigen::Matrix<double, 12, 6> K = s.P.block<12, 6>(0, 0) * S.inverse();  // P H^T S^-1, H = [I 0]
  const Eigen::Matrix<double, 12, 1> correction = K * innovation;
  s.T = se3::orthonormalize(s.T * se3::exp(correction.head<6>()));
  s.velocity += correction.tail<6>();
  Matrix12d IKH = Matrix12d::Identity();
  IKH.block<12, 6>(0, 0) -= K;
  // Joseph form keeps P symmetric positive definite in floating point.
  s.P = IKH * s.P * IKH.transpose() + K * measurementCovariance() * K.transpose();
  ++s.measurements;
  s.interval = dt;
  if (!s.T.matrix().allFinite() || !s.velocity.allFinite() || !s.P.allFinite()) {
    // Never let a numerical failure poison the prior: restart from this measurement.
    state_.reset();
    update(timestamp, T_world_cam);
  }
}

Eigen::Isometry3d PoseVelocityKalman::predict(double timestamp) const {
  if (!state_) return Eigen::Isometry3d::Identity();
  const State& s = *state_;
  if (s.measurements < 2) return s.T;
  double dt = timestamp - s.t;
  if (!(dt >= 0.0)) return s.T;
  if (s.interval > 0.0) dt = std::min(dt, 3.0 * s.interval);
  return se3::orthonormalize(s.T * se3::exp(s.velocity * dt));
}

void PoseVelocityKalman::relocalise(double timestamp, const Eigen::Isometry3d& T_world_cam) {
  if (state_ && state_->t == timestamp) state_ = before_last_update_;  // undo the failed frame's update
  before_last_update_.reset();
  if (!state_) {
    update(timestamp, T_world_cam);
    return;
  }
  State& s = *state_;
  if (s.measurements >= 2) propagate(s, timestamp);
  s.t = timestamp;
  s.T = T_world_cam;
  // The recovered pose is independent of the propagated one: drop the pose-velocity correlation.
  s.P.block<6, 6>(0, 0) = measurementCovariance();
  s.P.block<6, 6>(0, 6).setZero();
  s.P.block<6, 6>(6, 0).setZero();
}

}  // namespace rgbdslam
