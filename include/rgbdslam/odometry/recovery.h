#pragma once
// Recovery from a lost track (seed 003 Sect. VI-A, failsafe design): RecoveringTracker wraps any tracker, runs
// the health check (tracking_health.h) on each frame, and on a failure re-registers the frame against the last
// good keyframe with every Relocaliser (the widened feature search, the hypothesis grid of seed 001, any added
// ones). A candidate is accepted only when an alignment started from it -- the wrapped tracker's own alignment
// against its model (Tracker::trackFrom) where it has one, else ICP against the keyframe -- passes the health
// check and moves it by a small transformation; the healthy candidate with the most inliers wins. Nothing is
// committed here: the caller commits the outcome (Tracker::commit), and only then does the keyframe move.
// Unrecovered frames get the motion-model prediction: a failure never ends the run and never yields a
// non-finite pose.
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rgbdslam/odometry/features.h"
#include "rgbdslam/odometry/grid_tracker.h"
#include "rgbdslam/odometry/tracker.h"
#include "rgbdslam/odometry/tracking_health.h"

namespace rgbdslam {

/// What a relocaliser prepares from an image (features, contours), for the keyframe and for the frame at hand. A
/// frame that recovery accepts becomes the next keyframe (RecoveringTracker::commit), so on a run of recovered
/// frames (fast motion: every frame) each frame's preparation is reused once as the keyframe's instead of being
/// computed again. A frame is recognised by its timestamp and its depth buffer (frames are immutable once
/// tracked; the pipeline moves the tracked frame into the keyframe, so the buffer is the same).
template <class Prepared>
class PreparedFrames {
 public:
  /// The keyframe's and the frame's preparations; `prepare(image)` makes one, and the two that are needed run
  /// side by side (each relocaliser's preparation is largely one thread: OpenCV's ORB, the contour linking).
  template <class Prepare>
  std::pair<const Prepared&, const Prepared&> prepare(const RgbdFrame& keyframe, const RgbdFrame& frame,
                                                      Prepare&& prepare);
  /// How many of the two images prepare() would have to prepare now (0, 1 or 2).
  int pending(const RgbdFrame& keyframe, const RgbdFrame& frame) const;

 private:
  struct Key {
    double stamp = 0;
    const void* depth = nullptr;  ///< compared only, never read
    bool operator==(const Key& o) const { return stamp == o.stamp && depth == o.depth; }
  };
  static Key keyOf(const RgbdFrame& f) { return {f.timestamp, f.depth.data()}; }
  std::optional<Prepared> keyframe_, frame_;
  Key keyframe_key_, frame_key_;
};

/// Proposes a pose for a frame that failed to track. Implementations need not verify their candidate:
/// RecoveringTracker does (ICP against the keyframe + health check).
class Relocaliser {
 public:
  virtual ~Relocaliser() = default;
  virtual std::string name() const = 0;
  /// A candidate T_world_cam for `frame`, given the last good keyframe with its pose and the motion-model
  /// prediction for the frame; nullopt when there is none. Must not throw for blank or degenerate frames.
  virtual std::optional<Eigen::Isometry3d> relocalise(const RgbdFrame& frame, const RgbdFrame& keyframe,
                                                      const Eigen::Isometry3d& T_world_keyframe,
                                                      const Eigen::Isometry3d& T_world_predicted) = 0;
  /// What relocalise() needs from the two images (keypoints, contours), made ahead so that RecoveringTracker
  /// can run it side by side with other work; relocalise() makes whatever is still missing itself. The
  /// default prepares nothing.
  virtual void prepare(const RgbdFrame& /*frame*/, const RgbdFrame& /*keyframe*/) {}
  /// How many of the two images prepare() would still have to prepare (0 when it prepares nothing).
  virtual int preparationsPending(const RgbdFrame& /*frame*/, const RgbdFrame& /*keyframe*/) const { return 0; }
};

/// Hypothesis-grid re-registration against the keyframe (seed 001): the grid of TrackerConfig::grid widened by
/// RecoveryOptions::widening per axis, centred on the motion-model prediction, its winner refined by projective
/// ICP. Needs depth only, so it also works where the colour has no texture for features.
class GridRelocaliser final : public Relocaliser {
 public:
  GridRelocaliser(const TrackerConfig& config, const PinholeCamera& camera);
  std::string name() const override { return "grid"; }
  std::optional<Eigen::Isometry3d> relocalise(const RgbdFrame& frame, const RgbdFrame& keyframe,
                                              const Eigen::Isometry3d& T_world_keyframe,
                                              const Eigen::Isometry3d& T_world_predicted) override;
  void prepare(const RgbdFrame& frame, const RgbdFrame& keyframe) override;
  int preparationsPending(const RgbdFrame& frame, const RgbdFrame& keyframe) const override {
    return prepared_.pending(keyframe, frame);
  }

 private:
  /// The keyframe's and the frame's grid features, made where missing.
  std::pair<const GridFrame&, const GridFrame&> prepared(const RgbdFrame& frame, const RgbdFrame& keyframe);

  PyramidOptions pyramid_;
  GridOptions grid_;
  ProjectiveIcpOptions icp_;
  PinholeCamera camera_;
  PreparedFrames<GridFrame> prepared_;
};

/// Feature re-registration against the keyframe with a widened search: RecoveryOptions::widening times the
/// keypoints, inlier threshold and (squared) MSAC iterations of FeatureOptions, and the looser widened_ratio.
/// `camera`: ideal when the frames' colour is undistorted, with its distortion when the colour is raw.
class FeatureRelocaliser final : public Relocaliser {
 public:
  FeatureRelocaliser(const FeatureOptions& features, const RecoveryOptions& recovery, const PinholeCamera& camera);
  std::string name() const override { return "features"; }
  std::optional<Eigen::Isometry3d> relocalise(const RgbdFrame& frame, const RgbdFrame& keyframe,
                                              const Eigen::Isometry3d& T_world_keyframe,
                                              const Eigen::Isometry3d& T_world_predicted) override;
  void prepare(const RgbdFrame& frame, const RgbdFrame& keyframe) override;
  int preparationsPending(const RgbdFrame& frame, const RgbdFrame& keyframe) const override {
    return prepared_.pending(keyframe, frame);
  }
  const FeatureOptions& options() const { return options_; }
  const FeatureRegistration& last() const { return last_; }  ///< the last registration, for diagnostics

 private:
  /// The keyframe's and the frame's features, extracted where missing.
  std::pair<const FeatureFrame&, const FeatureFrame&> prepared(const RgbdFrame& frame, const RgbdFrame& keyframe);

  FeatureOptions options_;
  PinholeCamera camera_;
  PreparedFrames<FeatureFrame> prepared_;
  FeatureRegistration last_;
};

class RecoveringTracker final : public Tracker {
 public:
  /// Wraps `inner`; config supplies the health, recovery, feature, pyramid and ICP options and the motion
  /// model. Throws Error for invalid options or a null tracker.
  RecoveringTracker(std::unique_ptr<Tracker> inner, const TrackerConfig& config, const PinholeCamera& camera);
  /// Tried after the feature relocaliser, in the order added.
  void addRelocaliser(std::unique_ptr<Relocaliser> relocaliser);

  std::string name() const override { return inner_->name(); }
  /// As the wrapped tracker: when it ignores colour, the frames' colour stays raw (distorted) and the feature
  /// relocaliser undistorts its keypoints instead (extractFeatures).
  bool usesColour() const override { return inner_->usesColour(); }
  /// The inner estimate, judged; on a failure, the best verified recovery candidate or the prediction
  /// (tracked = false). Commits nothing.
  TrackingResult track(const RgbdFrame& frame) override;
  bool estimatesOnly() const override { return inner_->estimatesOnly(); }
  std::optional<TrackingResult> trackFrom(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_init) override {
    return inner_->trackFrom(frame, T_world_init);
  }
  /// Commits to the inner tracker, then moves the keyframe (Tracked, Recovered) and the motion prior.
  StageTimes commit(const std::shared_ptr<const RgbdFrame>& frame, const Eigen::Isometry3d& T_world_cam,
                    CommitKind kind) override;
  bool relocalise(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) override;

  /// Counters over the run so far.
  int recoveredFrames() const { return recovered_; }
  int failedFrames() const { return failed_; }
  const HealthReport& lastHealth() const { return last_health_; }

 private:
  struct Verified {
    TrackingResult result;
  };
  /// The candidate refined by the tracker's alignment (or ICP against the keyframe), if that is healthy and moved
  /// it by at most recovery.max_refinement_* (every candidate: the doubted estimate, no motion, the relocalisers').
  std::optional<Verified> verify(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_candidate, std::string& why);
  void rememberInliers();
  /// Why a healthy estimate is still doubted (recovery.doubt_*), or "" when it is not.
  std::string doubtAbout(const TrackingResult& r, const Eigen::Isometry3d& T_world_predicted) const;
  void setKeyframe(const std::shared_ptr<const RgbdFrame>& frame, const Eigen::Isometry3d& T_world_cam);

  std::unique_ptr<Tracker> inner_;
  TrackerConfig config_;
  PinholeCamera camera_;
  std::vector<std::unique_ptr<Relocaliser>> relocalisers_;
  MotionModel motion_;  ///< of the wrapper's output poses (the jump check and unrecovered frames)
  std::shared_ptr<const RgbdFrame> keyframe_;
  Eigen::Isometry3d T_world_keyframe_ = Eigen::Isometry3d::Identity();
  std::optional<FramePyramid> keyframe_pyramid_;  ///< built on the first failure after a keyframe change
  std::optional<FramePyramid> current_pyramid_;   ///< of the frame being recovered (trackers without trackFrom)
  double last_stamp_ = 0;
  bool first_ = true;
  int consecutive_failures_ = 0, recovered_ = 0, failed_ = 0;
  HealthReport last_health_;
  std::deque<double> recent_inliers_;  ///< inlier ratios of the last accepted frames (the doubt check)
  double pending_inlier_ratio_ = 0;
  /// Which relocalisers the last frame's search ran (not skipped as "not needed"); empty when the last frame was
  /// not searched. On a run of searched frames the ones after the first are prepared ahead too (track()).
  std::vector<char> ran_;
};

/// Recovery's choice between two verified results (RecoveryOptions::tighter_*): does `b` beat `a`?
bool betterRecoveryResult(const TrackingResult& b, const TrackingResult& a, const RecoveryOptions& options);

/// `inner` wrapped in a RecoveringTracker when config.robust.recovery.enabled, else `inner` itself.
std::unique_ptr<Tracker> withRecovery(std::unique_ptr<Tracker> inner, const TrackerConfig& config,
                                      const PinholeCamera& camera);

}  // namespace rgbdslam
