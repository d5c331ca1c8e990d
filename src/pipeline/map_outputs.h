#pragma once
// Outputs of the TSDF map after a run: mesh.ply, rendered PNG views, and map statistics for run.json.
#include <nlohmann/json.hpp>
#include <string>

#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/odometry/frame_to_model.h"

namespace rgbdslam {

/// The map outputs of `volume`: OUT/<mesh_name> (when mapping.write_mesh and mesh_name is not empty: "mesh.ply",
/// or "odometry_mesh.ply" when the back-end writes mesh.ply from its sub-maps) and OUT/view_<k>.png
/// (mapping.render_views views ray-cast in `volume` at poses spread over `trajectory`, which must be the poses in
/// the volume's frame), and fills report["map"] and report["outputs"] ("mesh" or "odometry_mesh", "views").
/// fused_submaps: `volume` is the back-end's sub-maps fused at their optimised poses (BackendResult::fused_volume,
/// when the tracker had no world volume of its own; its mesh.ply is the back-end's, so pass no mesh_name).
void writeMapOutputs(const TsdfVolume& volume, bool fused_submaps, const std::string& mesh_name,
                     const MappingOptions& options, const Trajectory& trajectory, const PinholeCamera& camera,
                     const std::string& out_dir, nlohmann::json& report);

}  // namespace rgbdslam
