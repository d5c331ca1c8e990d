#include "rgbdslam/odometry/frame_to_model.h"

#include "rgbdslam/odometry/frame_to_frame.h"

#include <cmath>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/preprocess/colour.h"
#include "rgbdslam/odometry/frame_to_frame.h"

namespace rgbdslam {

FrameToModelTracker::FrameToModelTracker(const TrackerConfig& config, const PinholeCamera& camera)
    : config_(config), camera_(camera.ideal()), motion_(config.motion_model, config.robust.kalman) {
  if (!camera_.valid()) fail("tracker '{}': invalid camera intrinsics", config.name);
  const double s = config_.mapping.raycast_scale;
  if (!(s > 0.0 && s <= 1.0)) fail("mapping.raycast_scale must be in (0, 1] (got {})", s);
  model_camera_ = camera_.scaled(s);
  // The model is smoother than a frame and the motion model seeds well, so pairs are gated tighter than frame
  // to frame (fr1_rpy_100 ATE 0.0457 m at 0.2 m, 0.0443 m at 0.1 m; docs/mapping.md).
  if (config_.mapping.icp_max_distance > 0.0f) config_.icp.max_distance = config_.mapping.icp_max_distance;
  if (!config_.mapping.icp_iterations.empty()) config_.icp.iterations = config_.mapping.icp_iterations;
  for (const int stride : config_.mapping.icp_strides)
    if (stride < 1) fail("tracker.mapping.icp_strides must all be >= 1 (got {})", stride);
  config_.icp.level_strides = config_.mapping.icp_strides;
  if (!(config_.mapping.photometric_weight >= 0.0f))
    fail("tracker.mapping.photometric_weight must be >= 0 (got {})", config_.mapping.photometric_weight);
  // Colour from another, uncalibrated camera (7-Scenes): an intensity residual would pull the pose towards the
  // colour camera's misalignment, so the term is off (TrackerConfig::colour_registered).
  config_.icp.photometric_weight = config_.colour_registered ? config_.mapping.photometric_weight : 0.0f;
  volume_ = std::make_unique<TsdfVolume>(config_.mapping.volume);
  active_ = volume_.get();
  source_strides_ = icpLevelStrides(config_.icp, config_.pyramid.levels);
}

void FrameToModelTracker::releaseOwnVolume() {
  recast_stamp_ = -1;
  const bool own = active_ == volume_.get();
  volume_ = std::make_unique<TsdfVolume>(config_.mapping.volume);
  if (own) active_ = volume_.get();
  model_ = RaycastResult{};
}

void FrameToModelTracker::setModelVolume(TsdfVolume* volume, const Eigen::Isometry3d& T_world_volume) {
  if (!volume) volume = volume_.get();
  if (!T_world_volume.matrix().allFinite()) fail("tracker '{}': non-finite model volume pose", name());
  const bool changed = volume != active_;
  if (changed) recast_stamp_ = -1;
  active_ = volume;
  T_world_active_ = volume == volume_.get() ? Eigen::Isometry3d::Identity() : T_world_volume;
  if (!changed || volume == volume_.get()) return;
  // The hand-over: the new sub-map starts with the surface the camera saw last, fused at the same poses.
  const Eigen::Isometry3d T_volume_world = T_world_active_.inverse();
  for (const auto& [frame, T_world_cam] : recent_) {
    active_->integrate(frame->depth, frame->colour, camera_, T_volume_world * T_world_cam);
    ++seeded_frames_;
  }
}

void FrameToModelTracker::setSeedFrames(int n) {
  if (n < 0) fail("tracker '{}': seed frames must be >= 0 (got {})", name(), n);
  seed_frames_ = n;
  while (int(recent_.size()) > seed_frames_) recent_.pop_front();
}

void FrameToModelTracker::predictModel(const Eigen::Isometry3d& T_world_cam, const DepthImage& fused_depth) {
  // The frame just fused at this pose bounds where each ray meets the surface: start there (mapping.md).
  predictInto(T_world_cam, config_.mapping.raycast_depth_hint ? &fused_depth : nullptr, model_, model_pyramid_);
  T_world_model_ = T_world_cam;
  has_model_ = true;
}

void FrameToModelTracker::predictInto(const Eigen::Isometry3d& T_world_cam, const DepthImage* depth_hint,
                                      RaycastResult& cast, FramePyramid& pyramid) const {
  const PyramidOptions& po = config_.pyramid;
  // The prediction is at raycast_scale of the input, so its normals use the depth-jump threshold of the
  // matching input pyramid level (doubling per halving), as buildFramePyramid does.
  const float jump0 = po.max_depth_jump / float(config_.mapping.raycast_scale);
  RaycastOptions ro;
  ro.normals = true;
  ro.max_normal_jump = jump0;
  ro.min_depth = po.min_depth;
  ro.max_depth = config_.mapping.raycast_max_depth;
  ro.depth_hint = depth_hint;
  ro.colour = photometric();
  // The model's vertices and normals are in the ray-cast camera's frame, so ICP is the same in any volume frame.
  active_->raycastInto(model_camera_, T_world_active_.inverse() * T_world_cam, ro, cast);
  pyramid.levels.resize(std::max(1, po.levels));
  PyramidLevel& base = pyramid.levels[0];
  base.camera = model_camera_;
  // The prediction becomes level 0 by swapping buffers: the next cast overwrites every pixel of the ones it
  // gets back (the normals' border stays zero), so nothing is copied or allocated per frame.
  std::swap(base.depth, cast.depth);
  std::swap(base.vertices, cast.vertices);
  std::swap(base.normals, cast.normals);
  for (int l = 1; l < int(pyramid.levels.size()); ++l) {
    PyramidLevel& level = pyramid.levels[l];
    const PyramidLevel& finer = pyramid.levels[l - 1];
    downsampleDepthInto(finer.depth, jump0 * float(1 << (l - 1)), level.depth);
    level.camera = finer.camera.scaled(0.5);
    level.camera.width = level.depth.width();
    level.camera.height = level.depth.height();
    computeVertexMapInto(level.depth, level.camera, level.vertices);
    computeNormalMapInto(level.vertices, jump0 * float(1 << l), level.normals);
  }
  if (photometric()) {
    greyImageInto(cast.colour, base.intensity);
    addCoarseIntensityLevels(pyramid);
  }
}

TrackingResult FrameToModelTracker::track(const RgbdFrame& frame) {
  TrackingResult result;
  Timer timer;
  // Only the pixels the strided ICP pairs get vertices and normals (the same values as a full pyramid's); the
  // luma levels keep their buffers for the photometric term below.
  buildFramePyramidInto(pending_, frame.depth, camera_, config_.pyramid, source_strides_);
  pending_stamp_ = frame.timestamp;
  // The photometric term (optional): the frame's luma against the model's ray-cast colour. The model's colour is
  // smoothed by its voxels and the half-resolution ray cast; a 3x3 mean of the frame matches it better
  // (noiseless synthetic room: ATE 1.47 -> 0.81 mm; fr1_rpy_100 unchanged at 0.019 m).
  if (photometric() && frame.colour.width() == frame.depth.width() && frame.colour.height() == frame.depth.height()) {
    greyImageInto(frame.colour, frame_grey_);
    boxBlur3Into(frame_grey_, pending_.levels[0].intensity);
    addCoarseIntensityLevels(pending_);
  } else {
    for (PyramidLevel& level : pending_.levels) level.intensity = GreyImage();  // no photometric term this frame
  }
  result.stage_ms.emplace_back("preprocess", timer.elapsedMs());
  timer.reset();
  if (!has_model_) {  // the first frame defines the world frame
    result.T_world_cam = Eigen::Isometry3d::Identity();
  } else {
    align(motion_.predict(frame.timestamp), result);
  }
  result.stage_ms.emplace_back("track", timer.elapsedMs());
  return result;
}

void FrameToModelTracker::align(const Eigen::Isometry3d& T_world_init, TrackingResult& result) const {
  alignAgainst(model_pyramid_, T_world_model_, T_world_init, result);
}

void FrameToModelTracker::alignAgainst(const FramePyramid& model, const Eigen::Isometry3d& T_world_model,
                                       const Eigen::Isometry3d& T_world_init, TrackingResult& result) const {
  const IcpResult icp = alignProjectivePointToPlane(pending_, model, T_world_model.inverse() * T_world_init, config_.icp);
  // A failed alignment keeps the initial pose; commit() then decides whether anything is fused.
  acceptAlignment({icp.T_target_source, icp.valid, icp.failure, icp.inlier_ratio, icp.rmse, icp.iterations,
                   icp.information},
                  T_world_model, T_world_init, config_.min_inlier_ratio, result);
}

std::optional<TrackingResult> FrameToModelTracker::trackFrom(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_init) {
  if (!has_model_ || frame.timestamp != pending_stamp_ || !T_world_init.matrix().allFinite()) return std::nullopt;
  TrackingResult result;
  Timer timer;
  // The model was predicted at the last committed pose. A candidate far from it (recovery after a fast motion)
  // sees another part of the model, and the projective pairs from that prediction are too few and too wrong
  // for the alignment to settle where the candidate's basin is: the model is predicted again at the candidate
  // (KinectFusion Sect. 3.4: the surface prediction comes from the pose being aligned), without the depth hint,
  // which holds only at the pose it was fused at (docs/mapping.md, Ninth round).
  // Another candidate of the same frame near one predicted for already (the grid's after the features') uses
  // that prediction: it is as close as a normal frame's is to the last committed pose.
  if (!farFrom(T_world_model_, T_world_init)) {
    align(T_world_init, result);
  } else {
    if (!(recast_stamp_ == pending_stamp_ && !farFrom(T_world_recast_, T_world_init))) {
      predictInto(T_world_init, nullptr, recast_, recast_pyramid_);
      T_world_recast_ = T_world_init;
      recast_stamp_ = pending_stamp_;
      ++recasts_;
    }
    alignAgainst(recast_pyramid_, T_world_recast_, T_world_init, result);
  }
  result.stage_ms.emplace_back("track", timer.elapsedMs());
  return result;
}

bool FrameToModelTracker::farFrom(const Eigen::Isometry3d& T_world_a, const Eigen::Isometry3d& T_world_b) const {
  return se3::beyond(T_world_a.inverse() * T_world_b, config_.mapping.recast_translation,
                     config_.mapping.recast_rotation_deg);
}

StageTimes FrameToModelTracker::commit(const std::shared_ptr<const RgbdFrame>& frame, const Eigen::Isometry3d& T_world_cam,
                                       CommitKind kind) {
  recast_stamp_ = -1;  // the model changes below
  StageTimes stages;
  if (!frame || !T_world_cam.matrix().allFinite()) fail("tracker '{}': commit of a null frame or non-finite pose", name());
  if (kind == CommitKind::Recovered) motion_.relocalise(frame->timestamp, T_world_cam);  // the velocity restarts
  else motion_.update(frame->timestamp, T_world_cam);
  if (kind == CommitKind::Rejected) {  // nothing reaches the map; the model stays where it was cast
    stages.emplace_back("integrate", 0.0);
    stages.emplace_back("raycast", 0.0);
    return stages;
  }
  Timer timer;
  active_->integrate(frame->depth, frame->colour, camera_, T_world_active_.inverse() * T_world_cam, twin_);
  if (seed_frames_ > 0) {
    recent_.emplace_back(frame, T_world_cam);
    if (int(recent_.size()) > seed_frames_) recent_.pop_front();
  }
  stages.emplace_back("integrate", timer.elapsedMs());
  timer.reset();
  predictModel(T_world_cam, frame->depth);
  stages.emplace_back("raycast", timer.elapsedMs());
  return stages;
}

bool FrameToModelTracker::relocalise(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) {
  if (!has_model_ || !T_world_cam.matrix().allFinite()) return false;
  // The motion prior restarts at the given pose; the map is untouched (only commit() fuses).
  motion_.relocalise(frame.timestamp, T_world_cam);
  return true;
}

}  // namespace rgbdslam
