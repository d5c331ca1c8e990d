#pragma once
// `rgbdslam run` with the back-end (seed 002): the pipeline hands every tracked frame to a SlamBackend and, at the
// end, writes the optimised trajectory as trajectory.txt (the odometry-only one as odometry_trajectory.txt),
// graph.g2o, cloud.ply and (TSDF sub-maps) mesh.ply, and adds the back-end's report (Table II timings, queues, latency, loops, ATE/RPE of
// both trajectories) to run.json under "backend".
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <tbb/global_control.h>

#include "rgbdslam/backend/slam_backend.h"
#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/odometry/tracker.h"

namespace rgbdslam {


class SlamBackendRunner {
 public:
  /// Starts the back-end when options.backend.enabled (otherwise every call is a no-op). With options.backend.sync
  /// TBB is limited to one thread while the runner lives, so that the front-end's parallel reductions (floating-point
  /// sums in a scheduling-dependent order) are deterministic too and runs are bit-identical.
  SlamBackendRunner(const BackendOptions& backend, const MappingOptions& mapping, const PinholeCamera& camera);
  ~SlamBackendRunner();
  bool enabled() const { return backend_ != nullptr; }
  /// fused: the frame is already in the open sub-map (openTsdfSubmapFor); it is only recorded.
  void addFrame(std::shared_ptr<const RgbdFrame> frame, const Eigen::Isometry3d& T_world_cam, double tracking_ms,
                bool fused = false, UnconfirmedMotion unconfirmed = {});
  /// Issue 12.2: the open TSDF sub-map that an accepted frame at T_world_cam goes into (SlamBackend::openSubmapFor),
  /// for the tracker to fuse it and ray-cast there; nullopt when the back-end is off or its sub-maps are not TSDFs.
  /// world_grid: a sub-map that starts here is laid on the world grid (TsdfSubmapModel::setVolumePose), for a
  /// tracker that fuses it as the twin of its world volume (issue 17).
  struct OpenTsdf {
    TsdfVolume* volume = nullptr;
    Eigen::Isometry3d T_world_volume = Eigen::Isometry3d::Identity();  ///< the volume frame in the world
  };
  std::optional<OpenTsdf> openTsdfSubmapFor(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam,
                                            bool world_grid = false);
  /// A rejected frame: its pose only (SlamBackend::addRejectedFrame).
  void addRejectedFrame(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam, double tracking_ms);
  /// Joins the back-end and optimises (SlamBackend::finish); nullopt when disabled. Writes nothing.
  std::optional<BackendResult> finishBackend();
  /// Writes the back-end's outputs (odometry_trajectory.txt, graph.g2o, cloud.ply, mesh.ply) into `out_dir`;
  /// `odometry` is the front-end's trajectory; its ATE/RPE and the back-end's report go into report["backend"].
  static void writeOutputs(const BackendResult& result, const Trajectory& odometry, bool write_mesh,
                           const std::string& out_dir, const std::optional<Trajectory>& ground_truth, double rpe_delta,
                           nlohmann::json& report);

 private:
  std::unique_ptr<tbb::global_control> single_thread_;
  std::unique_ptr<SlamBackend> backend_;
};

/// The "backend" block of the configuration table (config.cpp) as JSON and back.
nlohmann::json backendConfigToJson(const BackendOptions& options);
void backendConfigFromJson(const nlohmann::json& j, BackendOptions& options);

}  // namespace rgbdslam
