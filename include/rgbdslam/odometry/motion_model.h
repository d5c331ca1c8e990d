#pragma once
// Motion priors for the initial guess of each frame (seed 003 Sect. III-A: constant velocity; Sect. VI-A: a
// Kalman filter on pose and velocity, kalman_motion.h).
#include <Eigen/Geometry>
#include <optional>
#include <string>

#include "rgbdslam/odometry/kalman_motion.h"

namespace rgbdslam {

enum class MotionModelKind { None, ConstantVelocity, Kalman };
MotionModelKind parseMotionModel(const std::string& name);  ///< "none" | "constant-velocity" | "kalman"; Error otherwise
std::string toString(MotionModelKind kind);

/// Predicts the next camera pose from the last two, scaling the last twist by the ratio of frame intervals
/// so that a skipped frame does not halve the predicted motion.
class MotionModel {
 public:
  explicit MotionModel(MotionModelKind kind = MotionModelKind::ConstantVelocity, const KalmanOptions& kalman = {})
      : kind_(kind), kalman_(kalman) {}
  /// Records the pose of the frame at `timestamp`.
  void update(double timestamp, const Eigen::Isometry3d& T_world_cam);
  /// Pose predicted for `timestamp` (the last pose when there is no history or the kind is None).
  Eigen::Isometry3d predict(double timestamp) const;
  bool empty() const { return !last_; }
  /// Whether predict() extrapolates a measured motion; false before the second pose, after a re-anchoring that
  /// had none to keep, and for the None kind: the prediction is then the last pose, a guess of "no motion".
  bool predictsMotion() const { return kind_ != MotionModelKind::None && last_ && previous_; }
  /// Re-anchors the model at a recovered pose for `timestamp`: a sample already recorded at that stamp (the
  /// failed frame's) is dropped, the velocity from before it is kept and continues from the new pose.
  void relocalise(double timestamp, const Eigen::Isometry3d& T_world_cam);
  /// Replaces the pose recorded for `timestamp` (the last sample) by a corrected one -- a recovery that verified
  /// a better pose for the frame just tracked -- so the velocity is measured from the corrected pose. Without a
  /// sample at that stamp, and for the Kalman kind, the same as relocalise().
  void correct(double timestamp, const Eigen::Isometry3d& T_world_cam);

 private:
  struct Sample {
    double t;
    Eigen::Isometry3d T_world_cam;
  };
  MotionModelKind kind_;
  std::optional<Sample> last_, previous_, before_;  ///< before_: the one preceding previous_ (for relocalise)
  PoseVelocityKalman kalman_;                         ///< used when kind_ == Kalman
};

}  // namespace rgbdslam
