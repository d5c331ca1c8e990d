#pragma once
// The whole system behind one object: frames in, poses and a map out. `Slam` builds the stack from the
// configuration in one place -- undistortion, the tracker (tracker registry), moving-object masking, the tracking
// health check and loss recovery, the mapper that commits accepted frames to the TSDF, and seed 002's back-end --
// and runs it frame by frame, in the order of InfiniTAM's ITMBasicEngine::ProcessFrame:
//
//   estimate  the tracker aligns the frame to the model (it fuses nothing);
//   judge     the health check accepts the pose, or recovery finds and verifies another one;
//   commit    only an accepted pose is fused into the map and handed to the back-end.
//
// A frame that stays rejected is never fused anywhere. `rgbdslam run`, the benches, the tests, the ROS node and
// the Python module all drive this class; run reporting (run.json, plots, map files) lives apart, in
// run_reporter.h.
#include <Eigen/Geometry>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "rgbdslam/backend/slam_backend.h"
#include "rgbdslam/core/camera.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/ply.h"
#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/odometry/tracker.h"

namespace rgbdslam {

class FrameToModelTracker;
class MaskingTracker;
class RecoveringTracker;
class SlamBackendRunner;

/// What the system needs to know besides the sensor: the tracker stack and the back-end.
struct SlamOptions {
  TrackerConfig tracker;
  BackendOptions backend;  ///< backend.enabled = false: odometry and one TSDF only
  bool undistort = true;   ///< undistort depth (and colour, where used) when the camera has distortion
};

/// One processed frame.
struct FrameResult {
  std::size_t index = 0;   ///< 0-based count of frames processed since construction or reset()
  double timestamp = 0;
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();  ///< the front-end's (odometry) pose
  bool tracked = true;     ///< false: rejected and not recovered; the pose is the motion model's, nothing fused
  bool recovered = false;  ///< the health check rejected the first estimate and recovery replaced it
  bool committed = false;  ///< fused into the map (and handed to the back-end)
  double inlier_ratio = 0, rmse = 0;
  std::string message;     ///< why tracking failed or how it was recovered
  UnconfirmedMotion unconfirmed;  ///< TrackingResult::unconfirmed: widens the back-end's edge over this frame
  double frame_ms = 0;     ///< wall time of process() (undistortion, tracking, recovery, fusion, hand-over)
  std::vector<std::pair<std::string, double>> stage_ms;  ///< undistort, preprocess, track, recovery, integrate, ...
};

/// The end of a run.
struct SlamResult {
  Trajectory odometry;    ///< the front-end's poses, one per processed frame
  Trajectory trajectory;  ///< the back-end's optimised poses (== odometry without the back-end)
  std::optional<BackendResult> backend;  ///< graph, cloud, sub-map mesh and report, when the back-end ran
};

class Slam {
 public:
  /// Builds the stack for frames from `sensor` (its camera may have distortion: frames are undistorted here,
  /// once, for every source). Throws Error for an invalid configuration.
  Slam(const SensorConfig& sensor, const SlamOptions& options);
  ~Slam();
  Slam(const Slam&) = delete;
  Slam& operator=(const Slam&) = delete;

  /// Tracks, judges and commits one frame (depth in metres, 0 = none; colour RGB, may be empty) as read from
  /// the source. Never throws for a frame that cannot be tracked (the result says so); throws Error after finish().
  FrameResult process(RgbdFrame frame);
  /// Joins the back-end and optimises; the frame loop is over. Idempotent: a second call returns the same result.
  const SlamResult& finish();
  /// Lets go of the tracker's world volume (not with tracksSubmap(): that volume is the back-end's), for when its
  /// outputs are written and the frame loop is over: `rgbdslam run` calls it before finish() so that the back-end
  /// builds its map without the tracker's in memory (issue 13). process() throws Error afterwards; mesh() is
  /// the back-end's map after finish(), and empty before.
  void releaseTrackerMap();
  /// Forgets everything: the next frame defines a new world frame (back-end restarted).
  void reset();

  /// The front-end poses so far (the optimised ones come from finish()).
  const Trajectory& odometry() const { return odometry_; }
  /// The map as a coloured triangle mesh in the world frame: after finish() with TSDF sub-maps, the sub-maps at
  /// their optimised poses; before, the volume the tracker ray-casts (its world volume, or with tracksSubmap() the
  /// open sub-map only); empty for trackers without a dense map.
  TriangleMesh mesh() const;

  std::string trackerName() const;
  const SensorConfig& sensor() const { return sensor_; }
  /// The camera the tracker sees (ideal pinhole, after undistortion).
  const PinholeCamera& camera() const { return camera_; }
  const SlamOptions& options() const { return options_; }
  /// The TSDF frame-to-model tracker inside the stack, or nullptr for the other trackers.
  const FrameToModelTracker* mapper() const { return mapper_; }
  /// The moving-object masking stage, or nullptr without tracker.mask_moving.
  const MaskingTracker* masking() const { return masking_; }
  bool backendEnabled() const;
  /// Whether frames are undistorted here (options.undistort and a camera with distortion).
  bool undistorts() const { return undistort_; }
  /// Whether the tracker tracks against the back-end's open sub-map and fuses each frame there only (issue 12.2:
  /// backend.track_submap with the `tsdf` tracker and TSDF sub-maps); otherwise it keeps its own world volume.
  bool tracksSubmap() const { return tracks_submap_; }
  /// Whether the tracker fuses each accepted frame into the back-end's open sub-map along with its world volume
  /// (backend.fuse_with_tracker with the `tsdf` tracker, TSDF sub-maps and no track_submap).
  bool fusesSubmapWithTracker() const { return fuses_twin_; }
  /// Whether the photometric term was switched off because colour is not registered to depth.
  bool photometricDisabled() const { return photometric_disabled_; }

 private:
  void build();

  SensorConfig sensor_;
  PinholeCamera camera_;
  SlamOptions options_;
  bool undistort_ = false;
  bool photometric_disabled_ = false;
  UndistortMap undistort_map_;
  std::unique_ptr<Tracker> tracker_;
  FrameToModelTracker* mapper_ = nullptr;
  bool tracks_submap_ = false;
  bool fuses_twin_ = false;
  MaskingTracker* masking_ = nullptr;
  std::unique_ptr<SlamBackendRunner> backend_;
  Trajectory odometry_;
  std::optional<SlamResult> result_;
  std::size_t processed_ = 0;
  bool tracker_map_released_ = false;
};

/// The SlamOptions of a `rgbdslam run` configuration.
struct RunOptions;
SlamOptions slamOptions(const RunOptions& options);

}  // namespace rgbdslam
