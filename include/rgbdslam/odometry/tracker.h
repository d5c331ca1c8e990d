#pragma once
// The tracker interface every odometry method implements, and the factory that builds one by name.
#include <Eigen/Geometry>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/unconfirmed_motion.h"
#include "rgbdslam/core/se3.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/odometry/hypothesis_grid.h"
#include "rgbdslam/mapping/tsdf_volume.h"
#include "rgbdslam/odometry/motion_mask.h"
#include "rgbdslam/odometry/motion_model.h"
#include "rgbdslam/odometry/projective_icp.h"
#include "rgbdslam/odometry/robust_options.h"
#include "rgbdslam/preprocess/frame_pyramid.h"
#include "rgbdslam/preprocess/landmarks.h"
#include "rgbdslam/registration/registration.h"

namespace rgbdslam {

/// Every tracker option, with its default; parsed from YAML / flags only in the apps.
/// The TSDF map of the frame-to-model tracker ("tsdf") and how it is ray-cast for tracking.
struct MappingOptions {
  /// Voxel size, truncation, weights, swapping and memory budget. The pipeline's default bounds the map's RAM
  /// (24 MiB; the back-end's sub-maps get the same options) and spills only blocks that left the active table,
  /// so the budget never changes tracking (docs/mapping.md "Where the memory goes").
  TsdfOptions volume = [] {
    TsdfOptions o;
    o.memory_budget_mb = 24;
    o.spill_active = false;
    return o;
  }();
  double raycast_scale = 0.5;      ///< resolution of the model prediction relative to the input (0.5 = half VGA)
  float raycast_max_depth = 5.0f;  ///< rays end here (m)
  float icp_max_distance = 0.1f;   ///< ICP pair gate against the model (m, level 0); 0 = tracker.icp.max_distance
  /// Gauss-Newton steps per level against the model, finest first (empty = tracker.icp.iterations). The model
  /// is smooth and the prediction close, so it converges in fewer than frame to frame (docs/mapping.md).
  std::vector<int> icp_iterations{5, 3, 2};
  /// Every n-th row and column of the frame's pyramid levels is paired with the model, finest first (empty =
  /// tracker.icp.finest_level_stride). The model is ray-cast at half resolution, so each frame level has twice
  /// the model level's resolution and stride 2 meets each model pixel about once. fr1_rpy_100 ATE: [2, 1, 1]
  /// 0.0165 m, [3, 1, 1] 0.0169 m (0.44x the level-0 pairs), [3, 2, 1] 0.0169 m (0.25x the level-1 pairs);
  /// 7scenes_500 0.0311 m for all three (docs/mapping.md).
  std::vector<int> icp_strides{3, 2, 1};
  bool raycast_depth_hint = true;  ///< rays start 1 mu before the depth just fused at that pose (RaycastOptions)
  /// Tracker::trackFrom (recovery's verification of a candidate): a candidate further than this from the pose
  /// the model was last predicted at is aligned against a model predicted at the candidate itself (0 = never by
  /// this measure). fr1/rpy at every 2nd-4th frame, 9 sets: mean ATE 0.0188 -> 0.0146 m (docs/mapping.md).
  double recast_rotation_deg = 4.0;
  double recast_translation = 0.05;  ///< m
  /// Photometric term against the model's ray-cast colour (ProjectiveIcpOptions::photometric_weight; 0 = off).
  float photometric_weight = 0.05f;
  int render_views = 3;            ///< PNG views of the model written by `rgbdslam run` (0 = none)
  bool write_mesh = true;          ///< `rgbdslam run` writes mesh.ply
};

struct TrackerConfig {
  std::string name = "tsdf";                 ///< which tracker (see trackerNames())
  PyramidOptions pyramid;                    ///< depth filtering, pyramid and normals
  ProjectiveIcpOptions icp;                  ///< projective point-to-plane ICP (icp-p2l-projective)
  RegistrationOptions registration;          ///< the landmark ICP family (metric, solver, search set by the name)
  LandmarkOptions landmarks;                 ///< landmark extraction for the landmark ICP family
  GridOptions grid;                          ///< hypothesis-grid odometry (grid, grid+icp; seed 001)
  MotionModelKind motion_model = MotionModelKind::ConstantVelocity;  ///< initial guess for each frame
  double min_inlier_ratio = 0.15;  ///< below this the frame is reported as a tracking failure
  /// Reference policy of the frame-to-frame trackers: the last reference stays while the tracked motion since it
  /// is below both keyframe_translation (m) and keyframe_rotation_deg, and the inlier ratio against it is at
  /// least keyframe_min_inlier_ratio; otherwise the frame becomes the reference. 0 / 0 = every frame (frame to
  /// frame).
  double keyframe_translation = 0.0;
  double keyframe_rotation_deg = 0.0;
  double keyframe_min_inlier_ratio = 0.0;
  RobustTrackingOptions robust;    ///< features, health check, recovery, Kalman prior (robust_options.h)
  MappingOptions mapping;          ///< the TSDF model of the frame-to-model tracker ("tsdf")
  bool mask_moving = false;        ///< wrap the tracker in MaskingTracker (seed 003 Sect. III-E)
  MotionMaskOptions mask;          ///< the moving-object mask, when mask_moving
  /// Whether colour pixel (u, v) sees the point of depth pixel (u, v). Not a YAML key: Slam copies it from the
  /// sensor (camera.yaml `colour_registered`). False turns every colour match off, since colour from another,
  /// uncalibrated camera (7-Scenes) belongs to a neighbouring point: the tsdf tracker's photometric term, and the
  /// landmark ICP's 6-D search (it matches in 3-D, alpha 0).
  bool colour_registered = true;
};

struct TrackingResult {
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
  bool tracked = true;      ///< false: registration failed and the pose is the motion model's prediction
  double inlier_ratio = 0;  ///< of the registration
  double rmse = 0;          ///< registration residual (m)
  int iterations = 0;
  Matrix6d information = Matrix6d::Zero();  ///< of the frame-to-reference motion, twist order (rho, phi)
  std::string message;                      ///< why tracking failed, if it did
  bool recovered = false;  ///< tracking failed and the pose was recovered by re-registration (recovery.h)
  UnconfirmedMotion unconfirmed;  ///< set on a recovery after an unhealthy estimate that nothing confirmed
  std::vector<std::pair<std::string, double>> stage_ms;  ///< per-stage time for this frame
};

/// How the system judged a frame's estimate, as told to Tracker::commit.
enum class CommitKind {
  Tracked,    ///< the tracker's own estimate passed the health check
  Recovered,  ///< the estimate was rejected and recovery found and verified another pose
  Rejected,   ///< rejected and not recovered: the pose is the motion model's prediction; nothing is fused
};
const char* toString(CommitKind kind);

/// Per-stage wall times of one call ("integrate", "raycast", ...), in ms.
using StageTimes = std::vector<std::pair<std::string, double>>;

/// Estimate, judge, commit (InfiniTAM's ITMBasicEngine::ProcessFrame): track() estimates a frame's pose; the
/// caller judges it (health check, recovery: recovery.h) and then calls commit() exactly once with the pose it
/// accepted, or with the prediction and CommitKind::Rejected. A tracker with a map fuses only in commit(), so a
/// rejected frame never reaches the map. Frame-to-frame trackers that move their reference inside track()
/// (estimatesOnly() false) are reset to a pose decided elsewhere by relocalise().
class Tracker {
 public:
  virtual ~Tracker() = default;
  virtual std::string name() const = 0;
  /// Whether track() reads the colour image (the pipeline skips colour undistortion otherwise).
  virtual bool usesColour() const { return false; }
  /// Consumes the next frame (undistorted, metres) and returns its camera-to-world pose. The first frame
  /// defines the world frame. Never returns a non-finite pose.
  virtual TrackingResult track(const RgbdFrame& frame) = 0;
  /// Resets the tracker to a pose recovered from elsewhere (recovery.h): `frame`, the frame just passed to
  /// track(), becomes the reference at T_world_cam and the motion prior continues from there. Returns false
  /// when the tracker cannot be reset (the default).
  virtual bool relocalise(const RgbdFrame& /*frame*/, const Eigen::Isometry3d& /*T_world_cam*/) { return false; }
  /// A copy of this tracker in its current state (so a frame can be tracked tentatively and then again),
  /// or nullptr when the tracker cannot be copied.
  virtual std::unique_ptr<Tracker> clone() const { return nullptr; }

  /// True when track() and trackFrom() leave the tracker's state unchanged (all state changes in commit()): a
  /// frame can then be estimated again -- from another start, with another mask -- without clone().
  virtual bool estimatesOnly() const { return false; }
  /// Estimates the frame just passed to track() again, starting from T_world_init instead of the motion prior
  /// (recovery refines its candidates with the tracker's own registration against its model). nullopt when the
  /// tracker cannot (the default). Only for estimatesOnly() trackers.
  virtual std::optional<TrackingResult> trackFrom(const RgbdFrame& /*frame*/, const Eigen::Isometry3d& /*T_world_init*/) {
    return std::nullopt;
  }
  /// The judged pose of the frame last passed to track(): fuse it into the map (Tracked, Recovered) or only advance
  /// the motion state (Rejected). `frame` is shared so that a tracker may keep it (a keyframe) without a copy.
  /// Returns the stages it ran. The default does nothing (trackers without a map).
  virtual StageTimes commit(const std::shared_ptr<const RgbdFrame>& /*frame*/, const Eigen::Isometry3d& /*T_world_cam*/,
                            CommitKind /*kind*/) {
    return {};
  }
};

/// track() then commit() with the tracker's own verdict (Tracked, or Rejected at the returned prediction), for code
/// that drives a bare tracker without the health check (tests, benches); the commit's stages join the result's.
TrackingResult trackAndCommit(Tracker& tracker, const RgbdFrame& frame);

/// One entry of the tracker registry: the name `tracker.name` / `--tracker` selects, what it is in one line, and
/// how to build it.
struct TrackerEntry {
  std::string name;
  std::string description;
  std::function<std::unique_ptr<Tracker>(const TrackerConfig&, const PinholeCamera&)> make;
};
/// Every tracker, the default ("tsdf") first.
const std::vector<TrackerEntry>& trackerRegistry();

/// Builds the tracker `config.name` for images from `camera` (ideal pinhole; undistort first).
/// Throws Error for an unknown name, listing the known ones.
std::unique_ptr<Tracker> makeTracker(const TrackerConfig& config, const PinholeCamera& camera);
std::vector<std::string> trackerNames();

}  // namespace rgbdslam
