#pragma once
// What every frame-to-frame tracker shares: the motion-model seed (seed 003 Sect. III-A), the world frame
// set by the first frame, failures that keep the prediction instead of aborting, and the reference policy.
// A variant supplies how a frame is prepared (pyramid, landmarks, ...) and how two prepared frames align.
#include <optional>
#include <string>
#include <utility>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/odometry/tracker.h"

namespace rgbdslam {

/// One registration of the current frame onto the reference, in the tracker-independent form.
struct AlignmentOutcome {
  Eigen::Isometry3d T_ref_cur = Eigen::Isometry3d::Identity();
  bool valid = false;
  std::string failure;
  double inlier_ratio = 0, rmse = 0;
  int iterations = 0;
  Matrix6d information = Matrix6d::Zero();
};

/// Fills `result` from a registration onto a reference at T_world_reference: the registered pose when it is
/// valid with at least min_inlier_ratio, else the prediction with tracked = false and the reason (a failed
/// frame must never end the run or emit a NaN pose). Shared by the frame-to-frame and frame-to-model trackers.
inline void acceptAlignment(const AlignmentOutcome& a, const Eigen::Isometry3d& T_world_reference,
                            const Eigen::Isometry3d& T_world_predicted, double min_inlier_ratio,
                            TrackingResult& result) {
  result.iterations = a.iterations;
  result.inlier_ratio = a.inlier_ratio;
  result.rmse = a.rmse;
  result.information = a.information;
  if (a.valid && a.inlier_ratio >= min_inlier_ratio) {
    result.T_world_cam = T_world_reference * a.T_ref_cur;
  } else {
    result.tracked = false;
    result.message = a.valid ? "inlier ratio " + std::to_string(a.inlier_ratio) + " below threshold" : a.failure;
    result.T_world_cam = T_world_predicted;
  }
}

template <class Prepared>
class FrameToFrameTracker : public Tracker {
 public:
  std::string name() const override { return config_.name; }

  TrackingResult track(const RgbdFrame& frame) final {
    TrackingResult result;
    Timer timer;
    Prepared current = prepare(frame);
    result.stage_ms.emplace_back("preprocess", timer.elapsedMs());
    if (!reference_) {  // the first frame defines the world frame
      result.stage_ms.emplace_back("track", 0.0);
    } else {
      timer.reset();
      const Eigen::Isometry3d T_world_predicted = motion_.predict(frame.timestamp);
      const AlignmentOutcome a = align(current, *reference_, T_world_reference_.inverse() * T_world_predicted);
      result.stage_ms.emplace_back("track", timer.elapsedMs());
      acceptAlignment(a, T_world_reference_, T_world_predicted, config_.min_inlier_ratio, result);
    }
    motion_.update(frame.timestamp, result.T_world_cam);
    // After a failure the last good frame stays the reference (a blank or corrupt frame must not poison the
    // next registration), unless failures persist: then the scene has changed and the new frame takes over.
    consecutive_failures_ = result.tracked ? 0 : consecutive_failures_ + 1;
    if (result.tracked && keepReference(result)) {
      untaken_ = std::move(current);
      untaken_stamp_ = frame.timestamp;
    } else if (result.tracked || consecutive_failures_ > kMaxKeptReferenceFailures) {
      reference_ = std::move(current);
      T_world_reference_ = result.T_world_cam;
      reference_stamp_ = frame.timestamp;
      untaken_.reset();
    } else {
      untaken_ = std::move(current);  // kept for relocalise() of this same frame (no second preparation)
      untaken_stamp_ = frame.timestamp;
    }
    return result;
  }

  /// Makes `frame` the reference at T_world_cam. For the frame just tracked (a recovery that decided another
  /// pose for it) the prepared data of track() is reused and the motion model's sample of that frame is corrected,
  /// so the velocity follows the decided pose instead of staying at its value from before (MotionModel::correct).
  bool relocalise(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) override {
    if (untaken_ && untaken_stamp_ == frame.timestamp) {
      reference_ = std::move(untaken_);
    } else if (!(reference_ && reference_stamp_ == frame.timestamp)) {
      reference_ = prepare(frame);
    }
    untaken_.reset();
    reference_stamp_ = frame.timestamp;
    T_world_reference_ = T_world_cam;
    consecutive_failures_ = 0;
    motion_.correct(frame.timestamp, T_world_cam);
    return true;
  }

 protected:
  FrameToFrameTracker(const TrackerConfig& config, const PinholeCamera& camera)
      : config_(config), camera_(camera.ideal()), motion_(config.motion_model, config.robust.kalman) {
    if (!camera_.valid()) fail("tracker '{}': invalid camera intrinsics", config.name);
  }
  /// The per-frame data the variant registers (built from an undistorted frame, metres).
  virtual Prepared prepare(const RgbdFrame& frame) const = 0;
  /// Registers `current` onto `reference` from the initial guess T_ref_cur_init.
  virtual AlignmentOutcome align(const Prepared& current, const Prepared& reference,
                                 const Eigen::Isometry3d& T_ref_cur_init) const = 0;

  TrackerConfig config_;
  PinholeCamera camera_;  ///< ideal pinhole of the (undistorted) images

 private:
  /// The keyframe policy (TrackerConfig::keyframe_*): keep the reference after this tracked frame?
  bool keepReference(const TrackingResult& result) const {
    if (!reference_) return false;  // the first frame always becomes the reference
    if (!(config_.keyframe_translation > 0.0) && !(config_.keyframe_rotation_deg > 0.0)) return false;
    const Eigen::Isometry3d T_ref_cur = T_world_reference_.inverse() * result.T_world_cam;
    if (config_.keyframe_translation > 0.0 && T_ref_cur.translation().norm() >= config_.keyframe_translation)
      return false;
    if (config_.keyframe_rotation_deg > 0.0 &&
        Eigen::AngleAxisd(T_ref_cur.linear()).angle() * 180.0 / M_PI >= config_.keyframe_rotation_deg)
      return false;
    return result.inlier_ratio >= config_.keyframe_min_inlier_ratio;
  }

  static constexpr int kMaxKeptReferenceFailures = 5;
  MotionModel motion_;
  std::optional<Prepared> reference_;
  std::optional<Prepared> untaken_;  ///< the last frame prepared but not made the reference (its tracking failed)
  double reference_stamp_ = -1, untaken_stamp_ = -1;
  Eigen::Isometry3d T_world_reference_ = Eigen::Isometry3d::Identity();
  int consecutive_failures_ = 0;
};

}  // namespace rgbdslam
