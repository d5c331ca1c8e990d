#pragma once
// The KinectFusion tracker run frame to frame: each frame's pyramid is registered against the previous
// frame's by coarse-to-fine projective point-to-plane ICP, seeded by the motion model.
#include <optional>

#include "rgbdslam/odometry/tracker.h"

namespace rgbdslam {

class FrameToFrameIcpTracker final : public Tracker {
 public:
  FrameToFrameIcpTracker(const TrackerConfig& config, const PinholeCamera& camera);
  std::string name() const override { return config_.name; }
  TrackingResult track(const RgbdFrame& frame) override;

 private:
  TrackerConfig config_;
  PinholeCamera camera_;
  MotionModel motion_;
  std::optional<FramePyramid> reference_;  ///< the previous frame
  Eigen::Isometry3d T_world_reference_ = Eigen::Isometry3d::Identity();
  int consecutive_failures_ = 0;
  static constexpr int kMaxKeptReferenceFailures = 5;
};

}  // namespace rgbdslam
