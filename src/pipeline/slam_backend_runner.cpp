#include "rgbdslam/pipeline/slam_backend_runner.h"

#include <spdlog/spdlog.h>

#include <filesystem>

#include "rgbdslam/backend/tsdf_submap_model.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/eval/evaluate.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/io/ply.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"

namespace fs = std::filesystem;

namespace rgbdslam {

SlamBackendRunner::SlamBackendRunner(const BackendOptions& backend, const MappingOptions& mapping,
                                     const PinholeCamera& camera) {
  if (!backend.enabled) return;
  if (backend.sync)
    single_thread_ = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, 1);
  SubmapModelFactory factory;  // empty: the back-end's default, the point cloud of options.backend.cloud
  if (backend.submap_model == SubmapModelKind::Tsdf) {
    // Each sub-map's TSDF has the tracker's volume options (voxel, truncation, weights, colour, depth range, swap
    // folder and budget), whatever the tracker.
    TsdfSubmapOptions tsdf;
    tsdf.volume = mapping.volume;
    factory = tsdfModelFactory(tsdf);
  }
  backend_ = std::make_unique<SlamBackend>(backend, camera, std::move(factory));
}

SlamBackendRunner::~SlamBackendRunner() = default;

void SlamBackendRunner::addFrame(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam, double tracking_ms) {
  if (backend_) backend_->addFrame(frame, T_world_cam, tracking_ms);
}

void SlamBackendRunner::addRejectedFrame(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam,
                                         double tracking_ms) {
  if (backend_) backend_->addRejectedFrame(frame.index, frame.timestamp, T_world_cam, tracking_ms);
}

std::optional<BackendResult> SlamBackendRunner::finishBackend() {
  if (!backend_) return std::nullopt;
  return backend_->finish();
}

void SlamBackendRunner::writeOutputs(const BackendResult& result, const Trajectory& trajectory, bool write_mesh,
                                     const std::string& out_, const std::optional<Trajectory>& ground_truth,
                                     double rpe_delta, nlohmann::json& report) {
  nlohmann::json& j = report["backend"];
  j = result.report;
  const std::string odometry_path = (fs::path(out_) / "odometry_trajectory.txt").string();
  const std::string graph_path = (fs::path(out_) / "graph.g2o").string();
  const std::string cloud_path = (fs::path(out_) / "cloud.ply").string();
  if (!trajectory.empty()) writeTumTrajectory(odometry_path, trajectory, "rgbdslam odometry only (before the back-end)");
  writeG2o(graph_path, result.graph);
  Timer ply_timer;
  writePly(cloud_path, result.cloud);
  j["timing"]["map_creation"]["ply_write_ms"] = ply_timer.elapsedMs();
  j["outputs"] = {{"odometry_trajectory", odometry_path}, {"graph", graph_path}, {"cloud", cloud_path}};
  j["map"]["mesh_vertices"] = result.mesh.vertices.size();
  j["map"]["mesh_triangles"] = result.mesh.triangles.size();
  if (write_mesh && !result.mesh.vertices.empty()) {
    // The sub-maps' meshes at their optimised poses are the run's mesh.ply; writeMapOutputs then writes the
    // tracker's single volume as odometry_mesh.ply (as trajectory.txt / odometry_trajectory.txt).
    const std::string mesh_path = (fs::path(out_) / "mesh.ply").string();
    Timer mesh_timer;
    writePly(mesh_path, result.mesh);
    j["timing"]["map_creation"]["mesh_write_ms"] = mesh_timer.elapsedMs();
    j["outputs"]["mesh"] = mesh_path;
  }
  if (ground_truth && trajectory.size() >= 3) {
    try {
      const AteResult ate = computeAte(*ground_truth, trajectory);
      j["odometry_ate"] = toJson(ate, RpeResult{}).at("ate");
      RpeOptions rpe_options;
      rpe_options.delta = rpe_delta;
      try {
        j["odometry_rpe"] = toJson(ate, computeRpe(*ground_truth, trajectory, rpe_options)).at("rpe");
      } catch (const Error& e) {
        j["odometry_rpe_error"] = e.what();
      }
      spdlog::info("odometry only: ATE rmse {:.4f} m", ate.error.rmse);
    } catch (const Error& e) {
      j["odometry_evaluation_error"] = e.what();
    }
  }
  spdlog::info("back-end: {} sub-maps ({}), {} loops accepted, {} rejected; cloud {} points, mesh {} vertices",
               result.submaps, j["map"]["model"].get<std::string>(),
               j["loops"]["accepted"].get<std::size_t>(),
               j["loops"]["rejected_by_verification"].get<std::size_t>() +
                   j["loops"]["rejected_by_optimisation"].get<std::size_t>(),
               result.cloud.points.size(), result.mesh.vertices.size());
}

// backendConfigToJson / backendConfigFromJson: the "backend" key table lives in config.cpp with the others.

}  // namespace rgbdslam
