#pragma once
// Outputs of the TSDF map after a run: mesh.ply, rendered PNG views, and map statistics for run.json.
#include <nlohmann/json.hpp>
#include <string>

#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/odometry/frame_to_model.h"

namespace rgbdslam {

/// The map outputs of `volume`: OUT/mesh.ply (when mapping.write_mesh; OUT/odometry_mesh.ply when the back-end
/// wrote mesh.ply from its sub-maps, report["backend"]["outputs"]["mesh"]) and OUT/view_<k>.png (mapping.render_views
/// views ray-cast at poses spread over the trajectory), and fills report["map"] and report["outputs"].
/// fused_submaps: `volume` is the back-end's sub-maps fused at their optimised poses (BackendResult::fused_volume,
/// when the tracker had no world volume of its own): views and statistics only, mesh.ply is the back-end's.
void writeMapOutputs(const TsdfVolume& volume, bool fused_submaps, const MappingOptions& options,
                     const Trajectory& trajectory, const PinholeCamera& camera, const std::string& out_dir,
                     nlohmann::json& report);

}  // namespace rgbdslam
