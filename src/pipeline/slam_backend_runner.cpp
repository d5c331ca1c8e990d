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

nlohmann::json backendConfigToJson(const BackendOptions& o) {
  return {{"enabled", o.enabled},
          {"sync", o.sync},
          {"submap_translation", o.submap_translation},
          {"submap_rotation_deg", o.submap_rotation_deg},
          {"queue_capacity", o.queue_capacity},
          {"metric", toString(o.registration.metric)},
          {"alpha", o.registration.alpha},
          {"max_distance", o.registration.max_distance},
          {"landmarks", o.landmarks.count},
          {"min_inlier_ratio", o.min_inlier_ratio},
          {"registration_sigma_floor_translation", o.registration_sigma_floor_translation},
          {"registration_sigma_floor_rotation_deg", o.registration_sigma_floor_rotation_deg},
          {"frame_sigma_translation", o.frame_sigma_translation},
          {"frame_sigma_rotation_deg", o.frame_sigma_rotation_deg},
          {"odometry_sigma_translation", o.odometry_sigma_translation},
          {"odometry_sigma_rotation_deg", o.odometry_sigma_rotation_deg},
          {"loop_distance", o.loop_distance},
          {"loop_angle_deg", o.loop_angle_deg},
          {"loop_exclude_recent", o.loop_exclude_recent},
          {"loop_max_candidates", o.loop_max_candidates},
          {"loop_min_inlier_ratio", o.loop_min_inlier_ratio},
          {"loop_max_sigma_translation", o.loop_max_sigma_translation},
          {"loop_max_sigma_rotation_deg", o.loop_max_sigma_rotation_deg},
          {"loop_max_rmse", o.loop_max_rmse},
          {"loop_max_correction", o.loop_max_correction},
          {"loop_alpha", o.loop_alpha},
          {"loop_overlap_margin", o.loop_overlap_margin},
          {"loop_seed_turns", o.loop_seed_turns},
          {"loop_seed_turn_deg", o.loop_seed_turn_deg},
          {"loop_loss", o.optimizer.loop_loss},
          {"loop_loss_scale", o.optimizer.loop_loss_scale},
          {"outlier_chi2", o.optimizer.outlier_chi2},
          {"optimise_on_loop", o.optimise_on_loop},
          {"cloud_voxel", o.cloud.voxel_size},
          {"cloud_stride", o.cloud.stride},
          {"cloud_max_depth", o.cloud.max_depth},
          {"submap_model", toString(o.submap_model)}};
}

void backendConfigFromJson(const nlohmann::json& j, BackendOptions& o) {
  j.at("enabled").get_to(o.enabled);
  j.at("sync").get_to(o.sync);
  j.at("submap_translation").get_to(o.submap_translation);
  j.at("submap_rotation_deg").get_to(o.submap_rotation_deg);
  j.at("queue_capacity").get_to(o.queue_capacity);
  o.registration.metric = parseRegistrationMetric(j.at("metric").get<std::string>());
  j.at("alpha").get_to(o.registration.alpha);
  j.at("max_distance").get_to(o.registration.max_distance);
  j.at("landmarks").get_to(o.landmarks.count);
  j.at("min_inlier_ratio").get_to(o.min_inlier_ratio);
  j.at("registration_sigma_floor_translation").get_to(o.registration_sigma_floor_translation);
  j.at("registration_sigma_floor_rotation_deg").get_to(o.registration_sigma_floor_rotation_deg);
  j.at("frame_sigma_translation").get_to(o.frame_sigma_translation);
  j.at("frame_sigma_rotation_deg").get_to(o.frame_sigma_rotation_deg);
  j.at("odometry_sigma_translation").get_to(o.odometry_sigma_translation);
  j.at("odometry_sigma_rotation_deg").get_to(o.odometry_sigma_rotation_deg);
  j.at("loop_distance").get_to(o.loop_distance);
  j.at("loop_angle_deg").get_to(o.loop_angle_deg);
  j.at("loop_exclude_recent").get_to(o.loop_exclude_recent);
  j.at("loop_max_candidates").get_to(o.loop_max_candidates);
  j.at("loop_min_inlier_ratio").get_to(o.loop_min_inlier_ratio);
  j.at("loop_max_sigma_translation").get_to(o.loop_max_sigma_translation);
  j.at("loop_max_sigma_rotation_deg").get_to(o.loop_max_sigma_rotation_deg);
  j.at("loop_max_rmse").get_to(o.loop_max_rmse);
  j.at("loop_max_correction").get_to(o.loop_max_correction);
  j.at("loop_alpha").get_to(o.loop_alpha);
  j.at("loop_overlap_margin").get_to(o.loop_overlap_margin);
  j.at("loop_seed_turns").get_to(o.loop_seed_turns);
  j.at("loop_seed_turn_deg").get_to(o.loop_seed_turn_deg);
  j.at("loop_loss").get_to(o.optimizer.loop_loss);
  j.at("loop_loss_scale").get_to(o.optimizer.loop_loss_scale);
  j.at("outlier_chi2").get_to(o.optimizer.outlier_chi2);
  j.at("optimise_on_loop").get_to(o.optimise_on_loop);
  j.at("cloud_voxel").get_to(o.cloud.voxel_size);
  j.at("cloud_stride").get_to(o.cloud.stride);
  j.at("cloud_max_depth").get_to(o.cloud.max_depth);
  o.submap_model = parseSubmapModelKind(j.at("submap_model").get<std::string>());
  validate(o);
}

}  // namespace rgbdslam
