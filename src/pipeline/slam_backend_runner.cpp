#include "rgbdslam/pipeline/slam_backend_runner.h"

#include <spdlog/spdlog.h>

#include <filesystem>
#include <tuple>

#include "rgbdslam/backend/diagnostics.h"
#include "rgbdslam/backend/tsdf_submap_model.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/eval/evaluate.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/io/ply.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"

namespace fs = std::filesystem;

namespace rgbdslam {

namespace {

/// ATE rmse of `est` against the truth, or a negative value when it cannot be computed.
double ateRmse(const Trajectory& truth, const Trajectory& est) {
  if (est.size() < 3) return -1;
  try {
    return computeAte(truth, est).error.rmse;
  } catch (const Error&) {
    return -1;
  }
}

/// Issue 17's diagnosis, when the ground truth is known: every edge's and loop candidate's measurement against the
/// ground truth (chi2 under its claimed information), the ATE of the back-end's chain of sequential edges alone
/// (its own odometry) and of the frames at the true node poses (the floor set by the in-sub-map odometry).
void groundTruthDiagnostics(const BackendResult& result, const Trajectory& truth, nlohmann::json& j) {
  const std::size_t n = result.graph.T_world_node.size();
  if (n == 0 || result.submap_first_frame.size() != n) return;
  std::vector<double> node_stamps;
  for (std::size_t first : result.submap_first_frame) node_stamps.push_back(result.trajectory.at(first).timestamp);
  const auto node_truth = nodeTruth(truth, node_stamps);
  j["edges"] = toJson(checkEdgesAgainstTruth(result.graph, node_truth));
  // The chain of sequential edges alone, and the frames placed at the true node poses.
  std::vector<Eigen::Isometry3d> chain(n, result.graph.T_world_node[0]);
  for (const PoseGraphEdge& e : result.graph.edges)
    if (e.kind == EdgeKind::Sequential && e.to == e.from + 1) chain[e.to] = chain[e.from] * e.T_from_to;
  // Loop candidates (accepted or not) against the truth: what verification should have decided.
  nlohmann::json& list = j["loops"]["list"];
  std::size_t confusion[2][2] = {{0, 0}, {0, 0}};  // [truth good][accepted]
  for (std::size_t k = 0; k < result.loops.size() && k < list.size(); ++k) {
    const LoopRecord& l = result.loops[k];
    if (!node_truth.at(l.from) || !node_truth.at(l.to)) continue;
    const auto [et, er] = relativePoseError(l.T_from_to, node_truth[l.from]->inverse() * *node_truth[l.to]);
    const bool good = et <= kLoopTruthTranslation && er <= kLoopTruthRotationDeg;
    list[k]["truth_error_translation"] = et;
    list[k]["truth_error_rotation_deg"] = er;
    list[k]["truth_good"] = good;
    const auto [ct, cr] = relativePoseError(chain[l.from].inverse() * chain[l.to],
                                            node_truth[l.from]->inverse() * *node_truth[l.to]);
    list[k]["chain_error_translation"] = ct;  // what the odometry alone knew about this pair
    list[k]["chain_error_rotation_deg"] = cr;
    ++confusion[good][list[k]["accepted"].get<bool>()];
  }
  j["loops"]["truth_confusion"] = {
      {"note", "a candidate is good when its measured relative pose is within 2 cm and 1 deg of the truth"},
      {"good_accepted", confusion[1][1]}, {"good_rejected", confusion[1][0]},
      {"bad_accepted", confusion[0][1]}, {"bad_rejected", confusion[0][0]}};
  Trajectory chain_traj, true_node_traj;
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t end = i + 1 < n ? result.submap_first_frame[i + 1] : result.trajectory.size();
    const Eigen::Isometry3d T_node_world = result.graph.T_world_node[i].inverse();
    for (std::size_t f = result.submap_first_frame[i]; f < end; ++f) {
      const Eigen::Isometry3d T_submap_cam = T_node_world * result.trajectory[f].T_world_cam;
      chain_traj.push_back({result.trajectory[f].timestamp, chain[i] * T_submap_cam});
      if (node_truth[i]) true_node_traj.push_back({result.trajectory[f].timestamp, *node_truth[i] * T_submap_cam});
    }
  }
  j["chain_ate_rmse"] = ateRmse(truth, chain_traj);
  j["true_nodes_ate_rmse"] = ateRmse(truth, true_node_traj);
}

}  // namespace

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
    // Issue 13 (bounded memory): a sub-map the tracker does not ray-cast may send any block the current frame
    // does not touch to disk once over the budget (swapping is lossless: the sub-map's content is the same).
    if (!backend.track_submap) tsdf.volume.spill_active = true;
    factory = tsdfModelFactory(tsdf);
  }
  backend_ = std::make_unique<SlamBackend>(backend, camera, std::move(factory));
}

SlamBackendRunner::~SlamBackendRunner() = default;

void SlamBackendRunner::addFrame(std::shared_ptr<const RgbdFrame> frame, const Eigen::Isometry3d& T_world_cam,
                                 double tracking_ms, bool fused, UnconfirmedMotion unconfirmed) {
  if (backend_) backend_->addFrame(std::move(frame), T_world_cam, tracking_ms, fused, unconfirmed);
}

std::optional<SlamBackendRunner::OpenTsdf> SlamBackendRunner::openTsdfSubmapFor(const RgbdFrame& frame,
                                                                                const Eigen::Isometry3d& T_world_cam,
                                                                                bool world_grid) {
  if (!backend_) return std::nullopt;
  const SlamBackend::OpenSubmap open = backend_->openSubmapFor(frame, T_world_cam);
  auto* tsdf = dynamic_cast<TsdfSubmapModel*>(open.model);
  if (!tsdf) return std::nullopt;
  // A sub-map fused with the world volume lies on its grid: the volume frame is the world's (T_world_volume = I).
  if (world_grid && open.started) tsdf->setVolumePose(open.T_world_submap.inverse());
  return OpenTsdf{&tsdf->openVolume(), open.T_world_submap * tsdf->volumePose()};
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
  std::size_t mesh_vertices = result.mesh.vertices.size(), mesh_triangles = result.mesh.triangles.size();
  if (write_mesh && (result.fused_volume || !result.mesh.vertices.empty())) {
    // The sub-maps at their optimised poses are the run's mesh.ply (the tracker's single volume is
    // odometry_mesh.ply, as trajectory.txt / odometry_trajectory.txt). A fused volume is meshed block by block
    // into the file: the whole mesh is never in memory.
    const std::string mesh_path = (fs::path(out_) / "mesh.ply").string();
    Timer mesh_timer;
    if (result.fused_volume) std::tie(mesh_vertices, mesh_triangles) = result.fused_volume->writeMeshPly(mesh_path);
    else writePly(mesh_path, result.mesh);
    j["timing"]["map_creation"]["mesh_write_ms"] = mesh_timer.elapsedMs();
    j["outputs"]["mesh"] = mesh_path;
  }
  j["map"]["mesh_vertices"] = mesh_vertices;
  j["map"]["mesh_triangles"] = mesh_triangles;
  if (ground_truth) groundTruthDiagnostics(result, *ground_truth, j);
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
               result.cloud.points.size(), mesh_vertices);
}

// backendConfigToJson / backendConfigFromJson: the "backend" key table lives in config.cpp with the others.

}  // namespace rgbdslam
