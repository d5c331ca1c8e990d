#pragma once
// A Kalman filter on camera pose and velocity, the "Kalman filter based pose estimator" seed 003 Sect. VI-A
// proposes as the successor of the constant-velocity model (its Ref. [14]). Constant-velocity process model on
// SE(3) in error-state form: the state is (T_world_cam, nu) with nu the body-frame twist per second (rho, phi),
// the error is the right perturbation T = T_hat exp(d_xi), nu = nu_hat + d_nu, and
//   propagation:  T' = T exp(nu dt),  nu' = nu + w,  w ~ white-noise acceleration (spectral densities below)
//   measurement:  T_meas = T exp(n),  n ~ N(0, R)   (a tracked pose, its error in the camera frame)
// so F = [[Ad(exp(-nu dt)), dt I], [0, I]] (the SE(3) right Jacobian of nu dt taken as I, first order), H = [I 0].
#include <Eigen/Geometry>
#include <optional>

#include "rgbdslam/core/se3.h"

namespace rgbdslam {

struct KalmanOptions {
  double measurement_sigma_translation = 0.01;  ///< m, per tracked pose
  double measurement_sigma_rotation_deg = 0.5;  ///< degrees
  double acceleration_sigma = 1.0;              ///< m/s^2 / sqrt(Hz), white-noise linear acceleration
  double angular_acceleration_sigma_deg = 60.0; ///< deg/s^2 / sqrt(Hz)
};

/// Throws Error naming the option for a non-positive sigma.
void validate(const KalmanOptions& options);

using Matrix12d = Eigen::Matrix<double, 12, 12>;

class PoseVelocityKalman {
 public:
  explicit PoseVelocityKalman(const KalmanOptions& options = {});
  /// Fuses the tracked pose of the frame at `timestamp` (propagating the state there first). The first
  /// measurement sets the pose, the second also the velocity (by finite difference, so a noiseless constant
  /// velocity is followed exactly from the third frame on); later ones are Kalman updates.
  void update(double timestamp, const Eigen::Isometry3d& T_world_cam);
  /// Pose at `timestamp` by the process model (the last pose when there is no velocity yet). The
  /// extrapolation is clamped to 3 frame intervals, like the constant-velocity model.
  Eigen::Isometry3d predict(double timestamp) const;
  /// Re-anchors the filter at a recovered pose: a measurement already fused at `timestamp` is undone, the
  /// velocity from before it is kept, the pose is set and its covariance reset to the measurement noise.
  void relocalise(double timestamp, const Eigen::Isometry3d& T_world_cam);
  bool empty() const { return !state_; }
  const Vector6d& velocity() const { return state_->velocity; }
  const Matrix12d& covariance() const { return state_->P; }

 private:
  struct State {
    double t = 0;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    Vector6d velocity = Vector6d::Zero();
    Matrix12d P = Matrix12d::Identity();
    int measurements = 0;
    double interval = 0;  ///< last measurement interval (s), for the extrapolation clamp
  };
  void propagate(State& s, double timestamp) const;
  Matrix6d measurementCovariance() const;

  KalmanOptions options_;
  std::optional<State> state_, before_last_update_;
};

}  // namespace rgbdslam
