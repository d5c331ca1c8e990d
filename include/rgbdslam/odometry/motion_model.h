#pragma once
// Motion priors for the initial guess of each frame (seed 003 Sect. III-A: constant velocity).
#include <Eigen/Geometry>
#include <optional>
#include <string>

namespace rgbdslam {

enum class MotionModelKind { None, ConstantVelocity };
MotionModelKind parseMotionModel(const std::string& name);  ///< "none" | "constant-velocity"; Error otherwise
std::string toString(MotionModelKind kind);

/// Predicts the next camera pose from the last two, scaling the last twist by the ratio of frame intervals
/// so that a skipped frame does not halve the predicted motion.
class MotionModel {
 public:
  explicit MotionModel(MotionModelKind kind = MotionModelKind::ConstantVelocity) : kind_(kind) {}
  /// Records the pose of the frame at `timestamp`.
  void update(double timestamp, const Eigen::Isometry3d& T_world_cam);
  /// Pose predicted for `timestamp` (the last pose when there is no history or the kind is None).
  Eigen::Isometry3d predict(double timestamp) const;
  bool empty() const { return !last_; }

 private:
  struct Sample {
    double t;
    Eigen::Isometry3d T_world_cam;
  };
  MotionModelKind kind_;
  std::optional<Sample> last_, previous_;
};

}  // namespace rgbdslam
