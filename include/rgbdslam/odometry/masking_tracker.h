#pragma once
// A tracker wrapper that keeps moving people and objects out of tracking (seed 003 Sect. III-E):
//  1. the frame is tracked once with the previous frame's mask (dilated) applied, on a copy of the inner
//     tracker's state (Tracker::clone);
//  2. the motion mask is computed against the last frames with that pose;
//  3. the inner tracker (restored) tracks the frame again with the masked pixels' depth set to invalid, so
//     the mover is out of the registration and, since the masked frame becomes the inner tracker's next
//     reference, out of every later registration and any fusion inside the tracker;
//  4. each masked region's world centroid feeds a constant-velocity Kalman target tracker.
// Pass 2 is skipped when the new mask equals the one pass 1 used (static scenes: both empty). A tracker
// that cannot clone itself is tracked once with the previous frame's mask (the mask lags a frame).
#include <memory>

#include "rgbdslam/odometry/motion_mask.h"
#include "rgbdslam/odometry/tracker.h"

namespace rgbdslam {

class MaskingTracker final : public Tracker {
 public:
  MaskingTracker(std::unique_ptr<Tracker> inner, const PinholeCamera& camera, const MotionMaskOptions& options);

  std::string name() const override { return inner_->name(); }
  bool usesColour() const override { return inner_->usesColour() || options_.hog; }
  TrackingResult track(const RgbdFrame& frame) override;
  bool relocalise(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) override {
    return inner_->relocalise(frame, T_world_cam);
  }

  const TargetTracker& targets() const { return targets_; }
  /// The last frame's final mask (dilated), for inspection.
  const Mask& lastMask() const { return last_mask_; }
  /// Masked pixels (after dilation) summed over all frames, and frames re-tracked.
  std::size_t maskedPixels() const { return masked_pixels_; }
  std::size_t retrackedFrames() const { return retracked_frames_; }

 private:
  std::unique_ptr<Tracker> inner_;
  PinholeCamera camera_;
  MotionMaskOptions options_;
  MotionMasker masker_;
  TargetTracker targets_;
  Mask last_mask_;  ///< the previous frame's final mask
  std::size_t masked_pixels_ = 0, retracked_frames_ = 0;
};

}  // namespace rgbdslam
