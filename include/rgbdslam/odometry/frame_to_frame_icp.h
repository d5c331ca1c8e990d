#pragma once
// The KinectFusion tracker run frame to frame: each frame's pyramid is registered against the previous
// frame's by coarse-to-fine projective point-to-plane ICP, seeded by the motion model.
#include "rgbdslam/odometry/frame_to_frame.h"

namespace rgbdslam {

class FrameToFrameIcpTracker final : public FrameToFrameTracker<FramePyramid> {
 public:
  FrameToFrameIcpTracker(const TrackerConfig& config, const PinholeCamera& camera)
      : FrameToFrameTracker(config, camera) {}
  std::unique_ptr<Tracker> clone() const override { return std::make_unique<FrameToFrameIcpTracker>(*this); }

 private:
  FramePyramid prepare(const RgbdFrame& frame) const override;
  AlignmentOutcome align(const FramePyramid& current, const FramePyramid& reference,
                         const Eigen::Isometry3d& T_ref_cur_init) const override;
};

}  // namespace rgbdslam
