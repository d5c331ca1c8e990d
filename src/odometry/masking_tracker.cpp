#include "rgbdslam/odometry/masking_tracker.h"

#include <cstring>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"

namespace rgbdslam {

MaskingTracker::MaskingTracker(std::unique_ptr<Tracker> inner, const PinholeCamera& camera,
                               const MotionMaskOptions& options)
    : inner_(std::move(inner)), camera_(camera.ideal()), options_(options), masker_(camera, options), targets_(options) {
  if (!inner_) fail("masking tracker: no tracker to wrap");
}

TrackingResult MaskingTracker::track(const RgbdFrame& frame) {
  Timer timer;
  // Pass 1 on the previous (dilated) mask, grown to cover where the mover may have gone since.
  const Mask predicted = dilateMask(last_mask_, options_.predict_dilate_px);
  std::unique_ptr<Tracker> snapshot = inner_->clone();
  const RgbdFrame first_input = applyMask(frame, predicted);
  TrackingResult first = inner_->track(first_input);
  const double pass1_ms = timer.elapsedMs();

  timer.reset();
  MotionMasker::Result mask = masker_.compute(frame, first.T_world_cam);
  const double mask_ms = timer.elapsedMs();

  TrackingResult result;
  const bool same_mask = predicted.empty() ? maskCount(mask.mask) == 0
                                           : std::memcmp(predicted.data(), mask.mask.data(), predicted.size()) == 0;
  if (snapshot && !same_mask) {
    inner_ = std::move(snapshot);
    result = inner_->track(applyMask(frame, mask.mask));
    ++retracked_frames_;
  } else {
    result = std::move(first);
  }
  result.stage_ms.emplace_back("mask_pass1", pass1_ms);
  result.stage_ms.emplace_back("mask", mask_ms);

  masker_.push(frame.depth, result.T_world_cam);
  std::vector<Eigen::Vector3d> centroids;
  for (const MaskRegion& r : mask.regions) centroids.push_back(result.T_world_cam * r.centroid_cam);
  targets_.update(frame.timestamp, centroids);

  masked_pixels_ += maskCount(mask.mask);
  last_mask_ = std::move(mask.mask);
  return result;
}

}  // namespace rgbdslam
