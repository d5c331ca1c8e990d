#include "rgbdslam/odometry/recovery.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <tbb/parallel_invoke.h>
#include <tbb/task_group.h>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"

namespace rgbdslam {

template <class Prepared>
template <class Prepare>
std::pair<const Prepared&, const Prepared&> PreparedFrames<Prepared>::prepare(const RgbdFrame& keyframe,
                                                                               const RgbdFrame& frame,
                                                                               Prepare&& prepare) {
  const Key k = keyOf(keyframe), f = keyOf(frame);
  if (keyframe_ && keyframe_key_ == k && frame_ && frame_key_ == f) return {*keyframe_, *frame_};  // prepared ahead
  if (!(keyframe_ && keyframe_key_ == k) && frame_ && frame_key_ == k) {  // the last frame became the keyframe
    keyframe_ = std::move(frame_);
    keyframe_key_ = k;
  }
  frame_.reset();
  if (keyframe_ && keyframe_key_ == k) {
    frame_ = prepare(frame);
  } else {
    tbb::parallel_invoke([&] { keyframe_ = prepare(keyframe); }, [&] { frame_ = prepare(frame); });
    keyframe_key_ = k;
  }
  frame_key_ = f;
  return {*keyframe_, *frame_};
}

template <class Prepared>
int PreparedFrames<Prepared>::pending(const RgbdFrame& keyframe, const RgbdFrame& frame) const {
  const Key k = keyOf(keyframe), f = keyOf(frame);
  const bool have_keyframe = (keyframe_ && keyframe_key_ == k) || (frame_ && frame_key_ == k);
  const bool have_frame = frame_ && frame_key_ == f && keyframe_ && keyframe_key_ == k;
  return int(!have_keyframe) + int(!have_frame);
}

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

std::pair<const FeatureFrame&, const FeatureFrame&> FeatureRelocaliser::prepared(const RgbdFrame& frame,
                                                                                  const RgbdFrame& keyframe) {
  return prepared_.prepare(keyframe, frame, [&](const RgbdFrame& f) { return extractFeatures(f, camera_, options_); });
}

void FeatureRelocaliser::prepare(const RgbdFrame& frame, const RgbdFrame& keyframe) { prepared(frame, keyframe); }

std::optional<Eigen::Isometry3d> FeatureRelocaliser::relocalise(const RgbdFrame& frame, const RgbdFrame& keyframe,
                                                                const Eigen::Isometry3d& T_world_keyframe,
                                                                const Eigen::Isometry3d& /*T_world_predicted*/) {
  const auto [keyframe_features, current] = prepared(frame, keyframe);
  last_ = registerFeatures(current, keyframe_features, options_);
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
  if (!(ro.doubt_inlier_fraction >= 0.0 && ro.doubt_inlier_fraction < 1.0))
    fail("recovery.doubt_inlier_fraction must be in [0, 1) (got {})", ro.doubt_inlier_fraction);
  for (auto [key, v] : {std::pair{"doubt_rotation_deg", ro.doubt_rotation_deg}, {"doubt_translation", ro.doubt_translation},
                         {"doubt_motion_rotation_deg", ro.doubt_motion_rotation_deg},
                         {"doubt_motion_translation", ro.doubt_motion_translation},
                         {"confirm_translation", ro.confirm_translation},
                         {"confirm_rotation_deg", ro.confirm_rotation_deg}})
    if (!(v >= 0.0) || !std::isfinite(v)) fail("recovery.{} must be finite and >= 0 (got {})", key, v);
  if (!(ro.tighter_rmse_factor == 0.0 || (ro.tighter_rmse_factor >= 1.0 && std::isfinite(ro.tighter_rmse_factor))))
    fail("recovery.tighter_rmse_factor must be 0 (off) or a finite value >= 1 (got {})", ro.tighter_rmse_factor);
  if (!(ro.tighter_inlier_fraction >= 0.0 && ro.tighter_inlier_fraction <= 1.0))
    fail("recovery.tighter_inlier_fraction must be in [0, 1] (got {})", ro.tighter_inlier_fraction);
  if (ro.doubt_window < 1) fail("recovery.doubt_window must be >= 1 (got {})", ro.doubt_window);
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
  if (config.robust.recovery.grid_refinement_steps > 0)
    grid_.refinement_steps = config.robust.recovery.grid_refinement_steps;
  validate(grid_);
}

std::pair<const GridFrame&, const GridFrame&> GridRelocaliser::prepared(const RgbdFrame& frame,
                                                                        const RgbdFrame& keyframe) {
  return prepared_.prepare(keyframe, frame,
                           [&](const RgbdFrame& f) { return prepareGridFrame(f.depth, camera_, pyramid_, grid_); });
}

void GridRelocaliser::prepare(const RgbdFrame& frame, const RgbdFrame& keyframe) { prepared(frame, keyframe); }

std::optional<Eigen::Isometry3d> GridRelocaliser::relocalise(const RgbdFrame& frame, const RgbdFrame& keyframe,
                                                             const Eigen::Isometry3d& T_world_keyframe,
                                                             const Eigen::Isometry3d& T_world_predicted) {
  const auto [keyframe_grid, current] = prepared(frame, keyframe);
  const GridRegistration g =
      registerGrid(current, keyframe_grid, T_world_keyframe.inverse() * T_world_predicted, grid_, &icp_);
  if (!g.valid || !g.T_ref_cur.matrix().allFinite()) return std::nullopt;
  return T_world_keyframe * g.T_ref_cur;
}

void RecoveringTracker::addRelocaliser(std::unique_ptr<Relocaliser> relocaliser) {
  if (!relocaliser) fail("RecoveringTracker: null relocaliser");
  relocalisers_.push_back(std::move(relocaliser));
}

void RecoveringTracker::setKeyframe(const std::shared_ptr<const RgbdFrame>& frame, const Eigen::Isometry3d& T_world_cam) {
  keyframe_ = frame;  // shared with the caller: no copy of the images per good frame
  T_world_keyframe_ = T_world_cam;
  keyframe_pyramid_.reset();
}

std::optional<RecoveringTracker::Verified> RecoveringTracker::verify(const RgbdFrame& frame,
                                                                     const Eigen::Isometry3d& T_world_candidate,
                                                                     std::string& why) {
  if (!T_world_candidate.matrix().allFinite()) {
    why = "non-finite candidate";
    return std::nullopt;
  }
  TrackingResult check;
  if (inner_->estimatesOnly()) {
    // The candidate seeds the tracker's own registration against its model (seed 003 Sect. VI-A: tracking is
    // re-established by an alignment against what the map predicts, not only against one old frame).
    std::optional<TrackingResult> r = inner_->trackFrom(frame, T_world_candidate);
    if (!r) {
      why = "the tracker cannot align from a candidate";
      return std::nullopt;
    }
    if (!r->tracked) {
      why = "aligning against the model failed: " + r->message;
      return std::nullopt;
    }
    check = std::move(*r);
  } else {
    if (!current_pyramid_) current_pyramid_ = buildFramePyramid(frame.depth, camera_, config_.pyramid);
    if (!keyframe_pyramid_) keyframe_pyramid_ = buildFramePyramid(keyframe_->depth, camera_, config_.pyramid);
    const Eigen::Isometry3d T_kf_candidate = T_world_keyframe_.inverse() * T_world_candidate;
    const IcpResult icp = alignProjectivePointToPlane(*current_pyramid_, *keyframe_pyramid_, T_kf_candidate, config_.icp);
    if (!icp.valid) {
      why = "verifying ICP failed: " + icp.failure;
      return std::nullopt;
    }
    check.T_world_cam = T_world_keyframe_ * icp.T_target_source;
    check.inlier_ratio = icp.inlier_ratio;
    check.rmse = icp.rmse;
    check.information = icp.information;
  }
  const HealthReport h = checkTrackingHealth(check, nullptr, 0.0, config_.robust.health);
  if (!h.healthy) {
    why = "verifying alignment unhealthy: " + h.reason;
    return std::nullopt;
  }
  const Eigen::Isometry3d refinement = T_world_candidate.inverse() * check.T_world_cam;
  const double dt = refinement.translation().norm(), dr = so3::angle(refinement.linear()) * 180.0 / M_PI;
  const RecoveryOptions& ro = config_.robust.recovery;
  if (dt > ro.max_refinement_translation || dr > ro.max_refinement_rotation_deg) {
    why = fmt::format("verifying alignment moved the candidate by {:.3f} m, {:.2f} deg", dt, dr);
    return std::nullopt;
  }
  return Verified{std::move(check)};
}

bool betterRecoveryResult(const TrackingResult& b, const TrackingResult& a, const RecoveryOptions& options) {
  // x is much tighter than y: nearly as many pairs within the gate, much closer (MSAC's point, seed 003 Sect.
  // VI-A: a hypothesis is judged by how well its inliers fit, not only by how many there are).
  // The share of y's inliers x needs falls with how much tighter x is: tighter_inlier_fraction at
  // tighter_rmse_factor, and by as much again per further factor (log scale).
  const auto tighter = [&](const TrackingResult& x, const TrackingResult& y) {
    const double factor = options.tighter_rmse_factor;
    if (!(factor > 0.0) || !(x.rmse * factor <= y.rmse)) return false;
    double fraction = options.tighter_inlier_fraction;
    if (factor > 1.0 && x.rmse > 0.0)
      fraction = 1.0 - (1.0 - fraction) * std::log(y.rmse / x.rmse) / std::log(factor);
    return x.inlier_ratio >= fraction * y.inlier_ratio;
  };
  if (tighter(b, a)) return true;
  if (tighter(a, b)) return false;
  return b.inlier_ratio > a.inlier_ratio;
}

std::string RecoveringTracker::doubtAbout(const TrackingResult& r, const Eigen::Isometry3d& T_world_predicted) const {
  const RecoveryOptions& ro = config_.robust.recovery;
  if (ro.doubt_inlier_fraction > 0.0 && int(recent_inliers_.size()) >= std::min(3, ro.doubt_window)) {
    std::vector<double> recent(recent_inliers_.begin(), recent_inliers_.end());
    std::nth_element(recent.begin(), recent.begin() + recent.size() / 2, recent.end());
    const double reference = recent[recent.size() / 2];
    if (r.inlier_ratio < ro.doubt_inlier_fraction * reference)
      return fmt::format("inlier ratio {:.3f} < {:.2f} x {:.3f} (recent median)", r.inlier_ratio,
                         ro.doubt_inlier_fraction, reference);
  }
  double t = 0, deg = 0;
  // How far the estimate is from the prior says the prior was wrong only when the prior predicted a motion. With
  // no measured motion yet (the second frame, --motion none) the prior is the last pose, so the distance is the
  // frame's own motion: doubted, like a predicted one, only beyond the fast-motion bounds.
  if (!motion_.predictsMotion()) {
    if (se3::beyond(T_world_predicted.inverse() * r.T_world_cam, ro.doubt_motion_translation,
                    ro.doubt_motion_rotation_deg, &t, &deg))
      return fmt::format("fast motion: the estimate moves {:.3f} m, {:.2f} deg from the last accepted frame, "
                         "with no motion measured before it", t, deg);
  } else if (se3::beyond(T_world_predicted.inverse() * r.T_world_cam, ro.doubt_translation, ro.doubt_rotation_deg,
                         &t, &deg)) {
    return fmt::format("the estimate is {:.3f} m, {:.2f} deg from the motion prior", t, deg);
  }
  if (keyframe_ && se3::beyond(T_world_keyframe_.inverse() * T_world_predicted, ro.doubt_motion_translation,
                               ro.doubt_motion_rotation_deg, &t, &deg))
    return fmt::format("fast motion: the prior predicts {:.3f} m, {:.2f} deg since the last accepted frame", t, deg);
  return {};
}

TrackingResult RecoveringTracker::track(const RgbdFrame& frame) {
  const Eigen::Isometry3d T_world_predicted = motion_.predict(frame.timestamp);
  const double dt = frame.timestamp - last_stamp_;
  current_pyramid_.reset();
  const std::vector<char> ran_last = std::exchange(ran_, {});  // empty again unless this frame is searched
  TrackingResult r = inner_->track(frame);
  pending_inlier_ratio_ = r.inlier_ratio;
  if (first_) return r;  // the first frame defines the world: nothing to judge
  last_health_ = checkTrackingHealth(r, &T_world_predicted, dt, config_.robust.health);
  // Doubt: a healthy estimate may still be a wrong convergence from a wrong motion prior (fast motion); the
  // recovery candidates then compete with it before anything is committed.
  const std::string doubt = last_health_.healthy ? doubtAbout(r, T_world_predicted) : std::string();
  if (last_health_.healthy && doubt.empty()) return r;

  // Find the motion again before anything is committed (seed 003 Sect. VI-A). Every relocaliser proposes a pose
  // against the last good keyframe (the widened features, the hypothesis grid of seed 001), and for a tracker with
  // a model so does "no motion since the keyframe" (the motion prior's opposite guess); each candidate is verified
  // -- refined by the tracker's own alignment against its model where it can -- and the healthy one with the most
  // inliers wins, a doubted estimate included.
  Timer timer;
  std::optional<Verified> best;
  std::string attempts, by;
  // A frame-to-frame tracker's own inlier ratio (landmark pairs within its gate) and the verifying ICP's
  // (projective pairs against the keyframe) are different measures: the doubted estimate cannot compete with
  // the verified candidates on its own ratio. It is verified first by the same alignment that verifies every
  // candidate; when that moves it by no more than a candidate may be moved (max_refinement_*), the estimate is
  // confirmed and stands as it is, without the relocalisers. Trackers with a model (estimatesOnly) verify by
  // their own alignment, so their doubted estimate competes directly, as before.
  const bool frame_to_frame = !inner_->estimatesOnly();
  std::optional<TrackingResult> doubted;
  if (!doubt.empty()) {
    if (!frame_to_frame) {
      best = Verified{r};
    } else if (keyframe_) {
      std::string why;
      if (verify(frame, r.T_world_cam, why)) {
        r.stage_ms.emplace_back("recovery", timer.elapsedMs());
        return r;
      }
      attempts = "estimate: " + why;
      doubted = r;  // stands if no candidate verifies (healthy, only doubted)
    }
  }
  // Poses verified so far; a relocaliser's candidate that lands on one of them confirms it (two independent
  // starts, one basin), and the costlier relocalisers after it are not needed.
  const RecoveryOptions& ro = config_.robust.recovery;
  std::vector<Eigen::Isometry3d> verified_poses;
  if (best) verified_poses.push_back(best->result.T_world_cam);
  const auto samePose = [&ro](const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
    double t = 0, deg = 0;
    se3::beyond(a.inverse() * b, 0.0, 0.0, &t, &deg);
    return t <= ro.confirm_translation && deg <= ro.confirm_rotation_deg;
  };
  bool confirmed = false;
  auto consider = [&](const std::string& name, std::optional<Verified> verified, const std::string& why,
                      bool independent) {
    std::string outcome = why;
    if (verified) {
      outcome = fmt::format("inliers {:.3f}, rmse {:.4f} m", verified->result.inlier_ratio, verified->result.rmse);
      const Eigen::Isometry3d T = verified->result.T_world_cam;
      if (independent && (ro.confirm_translation > 0.0 || ro.confirm_rotation_deg > 0.0))
        for (const Eigen::Isometry3d& other : verified_poses) confirmed = confirmed || samePose(other, T);
      verified_poses.push_back(T);
      if (!best || betterRecoveryResult(verified->result, best->result, ro)) {
        best = std::move(verified);
        by = name;
      }
    }
    attempts += (attempts.empty() ? "" : "; ") + name + ": " + outcome;
  };
  if (keyframe_) {
    // The first relocaliser's preparation (OpenCV's ORB: one thread per image, and on a run of recovered frames
    // only the new frame's) runs side by side with the verification of "no motion" (the outcome is the same as in
    // turn). The later ones (the grid's contours and distance maps) are prepared ahead as well only when the last
    // frame's search ran them too: always preparing them was faster on fr1/rpy at every 3rd / 4th frame (10-15 %
    // less recovery time) but slower on tum_fr3_cabinet_kf58 (+8 %), where the search mostly stops before the
    // grid and the preparation then competed with the verification for the two cores (AMD EPYC,
    // docs/recovery.md); on a run of frames that need the grid, the last frame predicts this one.
    tbb::task_group preparing;
    for (std::size_t i = 0; i < relocalisers_.size(); ++i) {
      const bool ahead = i == 0 || (i < ran_last.size() && ran_last[i]);
      if (ahead && relocalisers_[i]->preparationsPending(frame, *keyframe_) > 0)
        preparing.run([this, &frame, i] { relocalisers_[i]->prepare(frame, *keyframe_); });
    }
    std::string still_why;
    std::optional<Verified> still;
    // "No motion" is a candidate like the others, bounded like them: left free, its alignment from the keyframe's
    // pose slid 26-34 cm (5-18 deg) into wrong basins with more pairs in the gate than the relocalisers' right poses
    // (fr1/rpy at every 8th frame, frames 9-12; docs/recovery.md), and a camera that really stopped moves it little.
    preparing.run_and_wait([&] {  // waits for the preparations even when the verification throws
      if (inner_->estimatesOnly()) still = verify(frame, T_world_keyframe_, still_why);
    });
    if (inner_->estimatesOnly()) consider("no-motion", std::move(still), still_why, /*independent=*/false);
    ran_.assign(relocalisers_.size(), 0);
    for (std::size_t i = 0; i < relocalisers_.size(); ++i) {
      const auto& relocaliser = relocalisers_[i];
      if (confirmed) {
        attempts += "; " + relocaliser->name() + ": not needed (two starts agree)";
        continue;
      }
      ran_[i] = 1;
      const auto candidate = relocaliser->relocalise(frame, *keyframe_, T_world_keyframe_, T_world_predicted);
      std::string why = "no candidate";
      std::optional<Verified> verified;
      if (candidate) verified = verify(frame, *candidate, why);
      consider(relocaliser->name(), std::move(verified), why, /*independent=*/true);
    }
  }
  StageTimes stages = std::move(r.stage_ms);
  stages.emplace_back("recovery", timer.elapsedMs());

  if (best && !by.empty()) {
    r = std::move(best->result);
    r.tracked = true;
    r.recovered = true;
    if (doubt.empty()) {
      // The estimate failed the health check, so nothing but this recovery places the frame. Unless a second,
      // verified start ends on the same pose, its distance from the motion prior is its uncertainty.
      const auto agreeing = std::count_if(verified_poses.begin(), verified_poses.end(),
                                          [&](const Eigen::Isometry3d& other) { return samePose(other, r.T_world_cam); });
      if (agreeing < 2) {  // the winner itself is one of them
        const Eigen::Isometry3d departure = T_world_predicted.inverse() * r.T_world_cam;
        r.unconfirmed = {departure.translation().norm(), so3::angle(departure.linear())};
      }
    }
    r.message = fmt::format("recovered by {} against the keyframe at {:.6f} after: {} ({})", by, keyframe_->timestamp,
                            doubt.empty() ? last_health_.reason : doubt, attempts);
  } else if (best || doubted) {
    r.message.clear();  // doubted, but no candidate did better: the estimate stands
  } else {
    r.T_world_cam = T_world_predicted;
    r.tracked = false;
    r.message = last_health_.reason + "; recovery failed (" + attempts + ")";
  }
  for (auto& s : r.stage_ms) stages.emplace_back("recovery_" + s.first, s.second);
  r.stage_ms = std::move(stages);
  // The doubt test compares the tracker's own ratios only (a frame-to-frame tracker's recovered frames carry the
  // verifying ICP's, see above, and are not remembered).
  if (!frame_to_frame) pending_inlier_ratio_ = r.inlier_ratio;
  return r;
}

StageTimes RecoveringTracker::commit(const std::shared_ptr<const RgbdFrame>& frame, const Eigen::Isometry3d& T_world_cam,
                                     CommitKind kind) {
  if (!frame) fail("RecoveringTracker: commit of a null frame");
  // A tracker that moves its reference inside track() is reset to the decided pose here (recovered), or to the
  // prediction (rejected: its reference must agree with what is reported).
  if (!inner_->estimatesOnly() && kind != CommitKind::Tracked) inner_->relocalise(*frame, T_world_cam);
  StageTimes stages = inner_->commit(frame, T_world_cam, kind);
  last_stamp_ = frame->timestamp;
  if (first_) {
    first_ = false;
    setKeyframe(frame, T_world_cam);
    motion_.update(frame->timestamp, T_world_cam);
    return stages;
  }
  switch (kind) {
    case CommitKind::Tracked:
      rememberInliers();
      setKeyframe(frame, T_world_cam);
      consecutive_failures_ = 0;
      motion_.update(frame->timestamp, T_world_cam);
      break;
    case CommitKind::Recovered:
      setKeyframe(frame, T_world_cam);
      if (inner_->estimatesOnly()) {
        rememberInliers();
        motion_.relocalise(frame->timestamp, T_world_cam);
      } else if (consecutive_failures_ == 0) {
        // A frame-to-frame tracker's recovered pose directly after an accepted frame is a measurement of the
        // motion since it: the velocity follows it (relocalise would keep the velocity of before the doubted
        // frame, and a run of doubted frames would then judge every estimate against an ever older motion).
        motion_.update(frame->timestamp, T_world_cam);
      } else {
        motion_.relocalise(frame->timestamp, T_world_cam);
      }
      consecutive_failures_ = 0;
      ++recovered_;
      break;
    case CommitKind::Rejected:
      motion_.update(frame->timestamp, T_world_cam);
      ++failed_;
      if (++consecutive_failures_ >= config_.robust.recovery.max_failures_before_rekey) {
        // The keyframe has not matched for a while: the scene has changed; start again from this frame.
        setKeyframe(frame, T_world_cam);
        consecutive_failures_ = 0;
      }
      break;
  }
  return stages;
}

void RecoveringTracker::rememberInliers() {
  recent_inliers_.push_back(pending_inlier_ratio_);
  while (int(recent_inliers_.size()) > std::max(1, config_.robust.recovery.doubt_window)) recent_inliers_.pop_front();
}

bool RecoveringTracker::relocalise(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) {
  const bool reset = inner_->relocalise(frame, T_world_cam);
  setKeyframe(std::make_shared<const RgbdFrame>(frame), T_world_cam);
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
