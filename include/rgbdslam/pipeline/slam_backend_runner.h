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

namespace rgbdslam {

struct RunOptions;

class SlamBackendRunner {
 public:
  /// Starts the back-end when options.backend.enabled (otherwise every call is a no-op). With options.backend.sync
  /// TBB is limited to one thread while the runner lives, so that the front-end's parallel reductions (floating-point
  /// sums in a scheduling-dependent order) are deterministic too and runs are bit-identical.
  SlamBackendRunner(const RunOptions& options, const PinholeCamera& camera);
  ~SlamBackendRunner();
  bool enabled() const { return backend_ != nullptr; }
  void addFrame(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam, double tracking_ms);
  /// Finishes the back-end, writes the outputs into options.out and replaces `trajectory` (the odometry) by the
  /// optimised one; the odometry's ATE/RPE go into report["backend"]. Returns false when disabled.
  bool finish(Trajectory& trajectory, const std::optional<Trajectory>& ground_truth, double rpe_delta,
              nlohmann::json& report);

 private:
  std::unique_ptr<tbb::global_control> single_thread_;
  std::unique_ptr<SlamBackend> backend_;
  std::string out_;
  bool write_mesh_ = true;  ///< mapping.write_mesh: mesh.ply from the sub-maps (when their model has a surface)
};

/// The "backend" block of the configuration table (config.cpp) as JSON and back.
nlohmann::json backendConfigToJson(const BackendOptions& options);
void backendConfigFromJson(const nlohmann::json& j, BackendOptions& options);

}  // namespace rgbdslam
