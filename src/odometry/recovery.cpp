#include "rgbdslam/odometry/recovery.h"

#include <cmath>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"

namespace rgbdslam {

FeatureRelocaliser::FeatureRelocaliser(const FeatureOptions& features, const RecoveryOptions& recovery,
                                       const PinholeCamera& camera)
    : options_(features), camera_(camera) {
  // Sect. VI-A asks for a return to the last good frame; the wider baseline that implies gets a wider search.
  const double w = std::max(1.0, recovery.widening);
  options_.max_features = int(std::lround(features.max_features * w));
  options_.ransac_iterations = int(std::lround(features.ransac_iterations * w * w));
  options_.inlier_threshold = features.inlier_threshold * w;
  options_.ratio = std::max(features.ratio, recovery.widened_ratio);
  validate(options_);
}

std::optional<Eigen::Isometry3d> FeatureRelocaliser::relocalise(const RgbdFrame& frame, const RgbdFrame& keyframe,
                                                                const Eigen::Isometry3d& T_world_keyframe,
                                                                const Eigen::Isometry3d& /*T_world_predicted*/) {
  if (keyframe.timestamp != keyframe_stamp_ || keyframe_features_.size() == 0) {
    keyframe_features_ = extractFeatures(keyframe, camera_, options_);
    keyframe_stamp_ = keyframe.timestamp;
  }
  const FeatureFrame current = extractFeatures(frame, camera_, options_);
  last_ = registerFeatures(current, keyframe_features_, options_);
  if (!last_.valid) return std::nullopt;
  return T_world_keyframe * last_.T_ref_cur;
}

RecoveringTracker::RecoveringTracker(std::unique_ptr<Tracker> inner, const TrackerConfig& config,
                                     const PinholeCamera& camera)
    : inner_(std::move(inner)),
      config_(config),
      camera_(camera.ideal()),
      motion_(config.motion_model, config.robust.kalman) {
  if (!inner_) fail("RecoveringTracker: no tracker to wrap");
  validate(config_.robust.health);
  const RecoveryOptions& ro = config_.robust.recovery;
  if (!(ro.widening >= 1.0)) fail("recovery.widening must be >= 1 (got {})", ro.widening);
  if (!(ro.max_refinement_translation > 0.0) || !(ro.max_refinement_rotation_deg > 0.0))
    fail("recovery.max_refinement_translation and max_refinement_rotation_deg must be > 0");
  if (ro.max_failures_before_rekey < 1)
    fail("recovery.max_failures_before_rekey must be >= 1 (got {})", ro.max_failures_before_rekey);
  // The pipeline undistorts colour only for trackers that use it (usesColour() below follows the wrapped
  // tracker, so recovery costs nothing per frame); otherwise the relocaliser undistorts its keypoints.
  const bool raw_colour = !inner_->usesColour() && !camera.distortion.isZero();
  relocalisers_.push_back(
      std::make_unique<FeatureRelocaliser>(config_.robust.features, ro, raw_colour ? camera : camera_));
  relocalisers_.push_back(std::make_unique<GridRelocaliser>(config_, camera_));  // when features find nothing
}

GridRelocaliser::GridRelocaliser(const TrackerConfig& config, const PinholeCamera& camera)
    : pyramid_(config.pyramid), grid_(config.grid), icp_(config.icp), camera_(camera.ideal()) {
  const double widening = config.robust.recovery.widening;
  for (int a = 0; a < 3; ++a) {
    grid_.translation_range[a] *= widening;
    grid_.rotation_range_deg[a] *= widening;
  }
  validate(grid_);
}

std::optional<Eigen::Isometry3d> GridRelocaliser::relocalise(const RgbdFrame& frame, const RgbdFrame& keyframe,
                                                             const Eigen::Isometry3d& T_world_keyframe,
                                                             const Eigen::Isometry3d& T_world_predicted) {
  if (!keyframe_grid_ || keyframe.timestamp != keyframe_stamp_) {
    keyframe_grid_ = prepareGridFrame(keyframe.depth, camera_, pyramid_, grid_);
    keyframe_stamp_ = keyframe.timestamp;
  }
  const GridFrame current = prepareGridFrame(frame.depth, camera_, pyramid_, grid_);
  const GridRegistration g =
      registerGrid(current, *keyframe_grid_, T_world_keyframe.inverse() * T_world_predicted, grid_, &icp_);
  if (!g.valid || !g.T_ref_cur.matrix().allFinite()) return std::nullopt;
  return T_world_keyframe * g.T_ref_cur;
}

void RecoveringTracker::addRelocaliser(std::unique_ptr<Relocaliser> relocaliser) {
  if (!relocaliser) fail("RecoveringTracker: null relocaliser");
  relocalisers_.push_back(std::move(relocaliser));
}

void RecoveringTracker::setKeyframe(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) {
  keyframe_ = frame;  // a copy (~2 MB at VGA): cheaper than features or a pyramid on every good frame
  T_world_keyframe_ = T_world_cam;
  keyframe_pyramid_.reset();
}

std::optional<RecoveringTracker::Verified> RecoveringTracker::verify(const FramePyramid& current,
                                                                     const Eigen::Isometry3d& T_world_candidate,
                                                                     std::string& why) {
  if (!T_world_candidate.matrix().allFinite()) {
    why = "non-finite candidate";
    return std::nullopt;
  }
  const Eigen::Isometry3d T_kf_candidate = T_world_keyframe_.inverse() * T_world_candidate;
  const IcpResult icp = alignProjectivePointToPlane(current, *keyframe_pyramid_, T_kf_candidate, config_.icp);
  if (!icp.valid) {
    why = "verifying ICP failed: " + icp.failure;
    return std::nullopt;
  }
  TrackingResult check;
  check.T_world_cam = T_world_keyframe_ * icp.T_target_source;
  check.inlier_ratio = icp.inlier_ratio;
  check.rmse = icp.rmse;
  check.information = icp.information;
  const HealthReport h = checkTrackingHealth(check, nullptr, 0.0, config_.robust.health);
  if (!h.healthy) {
    why = "verifying ICP unhealthy: " + h.reason;
    return std::nullopt;
  }
  const Eigen::Isometry3d refinement = T_kf_candidate.inverse() * icp.T_target_source;
  const double dt = refinement.translation().norm(), dr = so3::angle(refinement.linear()) * 180.0 / M_PI;
  const RecoveryOptions& ro = config_.robust.recovery;
  if (dt > ro.max_refinement_translation || dr > ro.max_refinement_rotation_deg) {
    why = fmt::format("verifying ICP moved the candidate by {:.3f} m, {:.2f} deg", dt, dr);
    return std::nullopt;
  }
  return Verified{check.T_world_cam, icp};
}

TrackingResult RecoveringTracker::track(const RgbdFrame& frame) {
  const Eigen::Isometry3d T_world_predicted = motion_.predict(frame.timestamp);
  const double dt = frame.timestamp - last_stamp_;
  TrackingResult r = inner_->track(frame);
  last_stamp_ = frame.timestamp;
  if (first_) {  // the first frame defines the world: nothing to check
    first_ = false;
    setKeyframe(frame, r.T_world_cam);
    motion_.update(frame.timestamp, r.T_world_cam);
    return r;
  }
  last_health_ = checkTrackingHealth(r, &T_world_predicted, dt, config_.robust.health);
  if (last_health_.healthy) {
    setKeyframe(frame, r.T_world_cam);
    consecutive_failures_ = 0;
    motion_.update(frame.timestamp, r.T_world_cam);
    return r;
  }

  // Failure: re-register against the last good keyframe (seed 003 Sect. VI-A).
  Timer timer;
  const FramePyramid current = buildFramePyramid(frame.depth, camera_, config_.pyramid);
  if (!keyframe_pyramid_) keyframe_pyramid_ = buildFramePyramid(keyframe_->depth, camera_, config_.pyramid);
  std::optional<Verified> recovered;
  std::string attempts, by;
  for (const auto& relocaliser : relocalisers_) {
    const auto candidate = relocaliser->relocalise(frame, *keyframe_, T_world_keyframe_, T_world_predicted);
    std::string why = "no candidate";
    if (candidate) recovered = verify(current, *candidate, why);
    if (recovered) {
      by = relocaliser->name();
      break;
    }
    attempts += (attempts.empty() ? "" : "; ") + relocaliser->name() + ": " + why;
  }
  r.stage_ms.emplace_back("recovery", timer.elapsedMs());

  if (recovered) {
    const bool reset = inner_->relocalise(frame, recovered->T_world_cam);
    r.T_world_cam = recovered->T_world_cam;
    r.tracked = true;
    r.recovered = true;
    r.inlier_ratio = recovered->icp.inlier_ratio;
    r.rmse = recovered->icp.rmse;
    r.information = recovered->icp.information;
    r.message = fmt::format("recovered by {} against the keyframe at {:.6f} after: {}{}", by, keyframe_->timestamp,
                            last_health_.reason, reset ? "" : " (the tracker could not be reset)");
    setKeyframe(frame, r.T_world_cam);
    motion_.relocalise(frame.timestamp, r.T_world_cam);
    consecutive_failures_ = 0;
    ++recovered_;
    return r;
  }
  // Unrecovered: the prediction stands. If the inner tracker accepted the frame (the health check overrode
  // it), move it to the prediction so that its reference pose agrees with what is reported.
  if (r.tracked) inner_->relocalise(frame, T_world_predicted);
  r.T_world_cam = T_world_predicted;
  r.tracked = false;
  r.message = last_health_.reason + "; recovery failed (" + attempts + ")";
  motion_.update(frame.timestamp, T_world_predicted);
  ++failed_;
  if (++consecutive_failures_ >= config_.robust.recovery.max_failures_before_rekey) {
    // The keyframe has not matched for a while: the scene has changed; start again from this frame.
    setKeyframe(frame, T_world_predicted);
    consecutive_failures_ = 0;
  }
  return r;
}

bool RecoveringTracker::relocalise(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) {
  const bool reset = inner_->relocalise(frame, T_world_cam);
  setKeyframe(frame, T_world_cam);
  motion_.relocalise(frame.timestamp, T_world_cam);
  consecutive_failures_ = 0;
  return reset;
}

std::unique_ptr<Tracker> withRecovery(std::unique_ptr<Tracker> inner, const TrackerConfig& config,
                                      const PinholeCamera& camera) {
  if (!config.robust.recovery.enabled) return inner;
  return std::make_unique<RecoveringTracker>(std::move(inner), config, camera);
}

}  // namespace rgbdslam
