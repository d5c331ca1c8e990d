#pragma once
// A tracker wrapper that keeps moving people and objects out of tracking (seed 003 Sect. III-E):
//  1. the frame is estimated once with the previous frame's mask (dilated) applied;
//  2. the motion mask is computed against the last frames with that pose;
//  3. the frame is estimated again with the masked pixels' depth set to invalid -- directly for trackers whose
//     track() only estimates (Tracker::estimatesOnly, e.g. tsdf), else on a copy of the inner tracker's state
//     taken before pass 1 (Tracker::clone);
//  4. commit() hands the inner tracker the masked frame, so the mover is out of the map and of every later
//     reference; each masked region's world centroid feeds a constant-velocity Kalman target tracker.
// Pass 2 is skipped when the new mask equals the one pass 1 used (static scenes: both empty). A tracker that can
// do neither is tracked once with the previous frame's mask (the mask lags a frame): logged, and singlePass().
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
  bool estimatesOnly() const override { return inner_->estimatesOnly(); }
  /// With the mask of the last track() applied.
  std::optional<TrackingResult> trackFrom(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_init) override;
  /// With the mask of the last track() applied (the mover stays out of the inner tracker's reference).
  bool relocalise(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) override;
  /// Commits the masked frame to the inner tracker and updates the mask history and the targets.
  StageTimes commit(const std::shared_ptr<const RgbdFrame>& frame, const Eigen::Isometry3d& T_world_cam,
                    CommitKind kind) override;
  /// True when the inner tracker can neither re-estimate nor be copied (one pass per frame, lagging mask).
  bool singlePass() const { return single_pass_; }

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
  Mask pending_mask_;  ///< the mask of the frame being judged (its estimate used it)
  std::vector<MaskRegion> pending_regions_;
  bool single_pass_ = false;
  std::size_t masked_pixels_ = 0, retracked_frames_ = 0;
};

}  // namespace rgbdslam
