#include "rgbdslam/pipeline/slam.h"

#include <spdlog/spdlog.h>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/odometry/frame_to_frame_registration.h"
#include "rgbdslam/odometry/frame_to_model.h"
#include "rgbdslam/odometry/masking_tracker.h"
#include "rgbdslam/odometry/recovery.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/pipeline/slam_backend_runner.h"

namespace rgbdslam {

SlamOptions slamOptions(const RunOptions& options) {
  SlamOptions o;
  o.tracker = options.tracker;
  o.backend = options.backend;
  o.undistort = options.undistort;
  return o;
}

Slam::Slam(const SensorConfig& sensor, const SlamOptions& options)
    : sensor_(sensor), camera_(sensor.camera.ideal()), options_(options) {
  if (!sensor_.camera.valid()) fail("invalid camera intrinsics for sensor '{}'", sensor_.name);
  // Colour from another, uncalibrated camera (7-Scenes): the trackers match no colour (TrackerConfig::
  // colour_registered: the tsdf tracker drops its photometric term, the landmark ICP seed 000's 6-D search).
  options_.tracker.colour_registered = sensor_.colour_registered;
  if (!sensor_.colour_registered) {
    RegistrationOptions resolved = options_.tracker.registration;  // with the tracker name's defaults
    const bool photometric = options_.tracker.name == "tsdf" && options_.tracker.mapping.photometric_weight > 0.0f;
    const bool photogeometric =
        configureRegistrationTracker(options_.tracker.name, resolved) && resolved.alpha > 0.0f;
    if (photometric)
      spdlog::warn("the colour images are not registered to depth (colour_registered: false): the tracker's "
                   "photometric term (tracker.mapping.photometric_weight) is off");
    if (photogeometric)
      spdlog::warn("the colour images are not registered to depth (colour_registered: false): {} matches "
                   "landmarks in 3-D (tracker.registration.alpha 0)",
                   options_.tracker.name);
    photometric_disabled_ = photometric || photogeometric;
  }
  undistort_ = options_.undistort && !sensor_.camera.distortion.isZero();
  if (undistort_) undistort_map_ = makeUndistortMap(sensor_.camera);
  build();
}

Slam::~Slam() = default;

void Slam::build() {
  // The stack, inside out: tracker -> masking (seed 003 Sect. III-E) -> health check and recovery (Sect. VI-A).
  std::unique_ptr<Tracker> tracker = makeTracker(options_.tracker, sensor_.camera);
  mapper_ = dynamic_cast<FrameToModelTracker*>(tracker.get());
  masking_ = nullptr;
  tracker_map_released_ = false;
  if (options_.tracker.mask_moving) {
    auto wrapped = std::make_unique<MaskingTracker>(std::move(tracker), sensor_.camera, options_.tracker.mask);
    masking_ = wrapped.get();
    tracker = std::move(wrapped);
  }
  tracker_ = withRecovery(std::move(tracker), options_.tracker, sensor_.camera);
  // Seed 002's back-end (sub-maps, pose graph, loops) on its own threads; a no-op when disabled.
  backend_ = std::make_unique<SlamBackendRunner>(options_.backend, options_.tracker.mapping, sensor_.camera);
  // Issue 12.2: one fusion per frame. The tracker's model is the back-end's open TSDF sub-map (seed 002 Sect.
  // III-1); a new sub-map is seeded with the last committed frames so that tracking does not go blind.
  tracks_submap_ = mapper_ && backend_->enabled() && options_.backend.track_submap &&
                   options_.backend.submap_model == SubmapModelKind::Tsdf;
  if (tracks_submap_) mapper_->setSeedFrames(options_.backend.submap_seed_frames);
  // Issue 17: otherwise the tracker fuses the open sub-map as the twin of its world volume (one projection).
  fuses_twin_ = mapper_ && backend_->enabled() && !tracks_submap_ && options_.backend.fuse_with_tracker &&
                options_.backend.submap_model == SubmapModelKind::Tsdf;
  odometry_.clear();
  result_.reset();
  processed_ = 0;
}

void Slam::reset() {
  backend_.reset();  // joins the back-end's threads before the new stack starts
  build();
}

bool Slam::backendEnabled() const { return backend_ && backend_->enabled(); }

std::string Slam::trackerName() const { return tracker_->name(); }

FrameResult Slam::process(RgbdFrame frame) {
  if (result_) fail("Slam::process after finish()");
  if (tracker_map_released_) fail("Slam::process after releaseTrackerMap()");
  if (frame.depth.width() != sensor_.camera.width || frame.depth.height() != sensor_.camera.height)
    fail("frame {} ({:.6f}): depth is {}x{}, the camera is {}x{}", frame.index, frame.timestamp, frame.depth.width(),
         frame.depth.height(), sensor_.camera.width, sensor_.camera.height);
  if (!odometry_.empty() && !(frame.timestamp > odometry_.back().timestamp))
    fail("frame {}: timestamp {:.6f} is not after the previous frame's {:.6f}", frame.index, frame.timestamp,
         odometry_.back().timestamp);
  FrameResult out;
  out.index = processed_++;
  out.timestamp = frame.timestamp;
  Timer frame_timer;
  if (undistort_) {  // once, here, for every source
    Timer t;
    // New images, not reused buffers: the frame is kept (keyframes, the back-end's queue) after this call.
    DepthImage depth;
    ColourImage colour;
    const bool with_colour = tracker_->usesColour() && !frame.colour.empty() && sensor_.colour_registered;
    static const ColourImage kNoColour;
    const ColourImage& colour_in = with_colour ? frame.colour : kNoColour;  // two lvalues: no copy of the image
    undistortInto(frame.depth, colour_in, undistort_map_, depth, colour);
    frame.depth = std::move(depth);
    if (with_colour) frame.colour = std::move(colour);
    out.stage_ms.emplace_back("undistort", t.elapsedMs());
  }

  // Estimate and judge: the tracker aligns, the health check accepts, or recovery finds and verifies another pose.
  TrackingResult r = tracker_->track(frame);
  const CommitKind kind = !r.tracked ? CommitKind::Rejected : r.recovered ? CommitKind::Recovered : CommitKind::Tracked;
  // Commit: only an accepted pose reaches the map (a rejected frame only advances the motion prior).
  const auto shared = std::make_shared<const RgbdFrame>(std::move(frame));
  if ((tracks_submap_ || fuses_twin_) && kind != CommitKind::Rejected) {
    // The sub-map this frame goes into (a new one at the motion limits), before it is fused: the tracker's model
    // (track_submap, seeded by the tracker), or the twin its own fusion pass also updates (laid on the world grid).
    Timer t;
    const auto open = backend_->openTsdfSubmapFor(*shared, r.T_world_cam, /*world_grid=*/fuses_twin_);
    if (!open) fail("the back-end has no open TSDF sub-map for frame {}", shared->index);
    if (tracks_submap_) mapper_->setModelVolume(open->volume, open->T_world_volume);
    else mapper_->setTwinVolume(open->volume);
    out.stage_ms.emplace_back("submap", t.elapsedMs());
  }
  StageTimes commit_stages = tracker_->commit(shared, r.T_world_cam, kind);
  if (fuses_twin_) mapper_->setTwinVolume(nullptr);
  for (auto& s : r.stage_ms) out.stage_ms.push_back(std::move(s));
  for (auto& s : commit_stages) out.stage_ms.push_back(std::move(s));
  out.T_world_cam = r.T_world_cam;
  out.tracked = r.tracked;
  out.recovered = r.recovered;
  out.committed = kind != CommitKind::Rejected;
  out.inlier_ratio = r.inlier_ratio;
  out.rmse = r.rmse;
  out.message = std::move(r.message);
  out.unconfirmed = r.unconfirmed;
  const double tracking_ms = frame_timer.elapsedMs();
  odometry_.push_back({out.timestamp, out.T_world_cam});
  // The back-end gets the accepted frames to fuse into its sub-maps, and the rejected ones as poses only. What
  // that costs this thread is the stage "submap_fusion" and counts in frame_ms: only the record where the tracker
  // fused the sub-map already (track_submap, or the twin fusion inside stage "integrate"), the fusion itself with
  // --sync, else the hand-over to the back-end's fusion thread (waiting only when it is queue_capacity frames
  // behind, and at a sub-map's end for its last fusions).
  Timer backend_timer;
  if (out.committed)
    backend_->addFrame(shared, out.T_world_cam, tracking_ms, /*fused=*/tracks_submap_ || fuses_twin_,
                       out.unconfirmed);
  else backend_->addRejectedFrame(*shared, out.T_world_cam, tracking_ms);
  if (backend_->enabled()) out.stage_ms.emplace_back("submap_fusion", backend_timer.elapsedMs());
  out.frame_ms = frame_timer.elapsedMs();
  return out;
}

void Slam::releaseTrackerMap() {
  if (!mapper_ || tracks_submap_) return;
  mapper_->releaseOwnVolume();
  tracker_map_released_ = true;
}

const SlamResult& Slam::finish() {
  if (result_) return *result_;
  SlamResult result;
  result.odometry = odometry_;
  // The back-end closes the open sub-map: the tracker lets go of it first.
  if (tracks_submap_) mapper_->setModelVolume(nullptr, Eigen::Isometry3d::Identity());
  result.backend = backend_->finishBackend();
  if (result.backend && result.backend->trajectory.size() == odometry_.size()) {
    result.trajectory = result.backend->trajectory;
  } else {
    if (result.backend)
      spdlog::warn("the back-end's trajectory has {} poses for {} frames; the trajectory is the odometry",
                   result.backend->trajectory.size(), odometry_.size());
    result.trajectory = odometry_;
  }
  result_ = std::move(result);
  return *result_;
}

TriangleMesh Slam::mesh() const {
  if (result_ && result_->backend && (result_->backend->fused_volume || !result_->backend->mesh.vertices.empty()))
    return result_->backend->mapMesh();
  if (!mapper_ || tracker_map_released_) return {};
  TriangleMesh mesh = mapper_->volume().extractMesh();
  const Eigen::Isometry3f T = mapper_->volumePose().cast<float>();
  if (!T.matrix().isIdentity())
    for (Eigen::Vector3f& v : mesh.vertices) v = T * v;
  return mesh;
}

}  // namespace rgbdslam
