#include "rgbdslam/odometry/masking_tracker.h"

#include <spdlog/spdlog.h>

#include <cstring>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"

namespace rgbdslam {

MaskingTracker::MaskingTracker(std::unique_ptr<Tracker> inner, const PinholeCamera& camera,
                               const MotionMaskOptions& options)
    : inner_(std::move(inner)), camera_(camera.ideal()), options_(options), masker_(camera, options), targets_(options) {
  if (!inner_) fail("masking tracker: no tracker to wrap");
  if (!inner_->estimatesOnly() && !inner_->clone()) {
    single_pass_ = true;
    spdlog::warn("--mask-moving: tracker '{}' can neither re-estimate a frame nor be copied, so each frame is tracked "
                 "once with the previous frame's mask (the mask lags one frame)",
                 inner_->name());
  }
}

TrackingResult MaskingTracker::track(const RgbdFrame& frame) {
  Timer timer;
  // Pass 1 on the previous (dilated) mask, grown to cover where the mover may have gone since.
  const Mask predicted = dilateMask(last_mask_, options_.predict_dilate_px);
  // A tracker whose track() changes its state is copied first, so that pass 2 starts from the same state.
  std::unique_ptr<Tracker> snapshot = inner_->estimatesOnly() || single_pass_ ? nullptr : inner_->clone();
  TrackingResult first = inner_->track(applyMask(frame, predicted));
  const double pass1_ms = timer.elapsedMs();

  timer.reset();
  MotionMasker::Result mask = masker_.compute(frame, first.T_world_cam);
  const double mask_ms = timer.elapsedMs();

  TrackingResult result;
  const bool same_mask = predicted.empty() ? maskCount(mask.mask) == 0
                                           : std::memcmp(predicted.data(), mask.mask.data(), predicted.size()) == 0;
  if (!same_mask && (inner_->estimatesOnly() || snapshot)) {
    if (snapshot) inner_ = std::move(snapshot);
    result = inner_->track(applyMask(frame, mask.mask));
    ++retracked_frames_;
    pending_mask_ = std::move(mask.mask);
  } else {
    result = std::move(first);
    pending_mask_ = same_mask ? std::move(mask.mask) : predicted;  // the mask the estimate was made with
  }
  pending_regions_ = std::move(mask.regions);
  result.stage_ms.emplace_back("mask_pass1", pass1_ms);
  result.stage_ms.emplace_back("mask", mask_ms);
  return result;
}

std::optional<TrackingResult> MaskingTracker::trackFrom(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_init) {
  return inner_->trackFrom(applyMask(frame, pending_mask_), T_world_init);
}

bool MaskingTracker::relocalise(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) {
  return inner_->relocalise(applyMask(frame, pending_mask_), T_world_cam);  // the mover stays out of the reference
}

StageTimes MaskingTracker::commit(const std::shared_ptr<const RgbdFrame>& frame, const Eigen::Isometry3d& T_world_cam,
                                  CommitKind kind) {
  if (!frame) fail("masking tracker: commit of a null frame");
  // The masked pixels are never fused: the map and every later reference hold the static scene only.
  StageTimes stages = inner_->commit(std::make_shared<const RgbdFrame>(applyMask(*frame, pending_mask_)), T_world_cam, kind);
  masker_.push(frame->depth, T_world_cam);
  std::vector<Eigen::Vector3d> centroids;
  for (const MaskRegion& r : pending_regions_) centroids.push_back(T_world_cam * r.centroid_cam);
  targets_.update(frame->timestamp, centroids);
  masked_pixels_ += maskCount(pending_mask_);
  last_mask_ = std::move(pending_mask_);
  pending_mask_ = Mask{};
  pending_regions_.clear();
  return stages;
}

}  // namespace rgbdslam
