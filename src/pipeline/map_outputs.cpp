#include "map_outputs.h"

#include <spdlog/spdlog.h>

#include <filesystem>

#include "rgbdslam/core/timer.h"
#include "rgbdslam/io/image_io.h"
#include "rgbdslam/io/ply.h"

namespace fs = std::filesystem;

namespace rgbdslam {

void writeMapOutputs(const TsdfVolume& volume, bool fused_submaps, const std::string& mesh_name,
                     const MappingOptions& options, const Trajectory& trajectory, const PinholeCamera& camera,
                     const std::string& out_dir, nlohmann::json& report) {
  const TsdfStats stats = volume.stats();
  nlohmann::json map = {{"source", fused_submaps ? "back-end sub-maps fused at their optimised poses" : "tracker"},
                        {"integrated_frames", volume.integratedFrames()},
                        {"blocks_active", stats.active_blocks},
                        {"blocks_host", stats.host_blocks},
                        {"blocks_disk", stats.disk_blocks},
                        {"blocks_written_to_disk", stats.blocks_written_to_disk},
                        {"blocks_read_from_disk", stats.blocks_read_from_disk},
                        {"voxel_ram_mb", stats.ram_bytes / 1048576.0},
                        {"voxel_ram_peak_mb", stats.peak_ram_bytes / 1048576.0}};
  if (options.write_mesh && !mesh_name.empty()) {
    Timer timer;
    const std::string path = (fs::path(out_dir) / mesh_name).string();
    // Written block by block as it is extracted: the whole mesh is never in memory (docs/mapping.md).
    const auto [vertices, triangles] = volume.writeMeshPly(path);
    map["mesh_vertices"] = vertices;
    map["mesh_triangles"] = triangles;
    map["mesh_s"] = timer.elapsedMs() / 1000.0;
    report["outputs"][mesh_name == "mesh.ply" ? "mesh" : "odometry_mesh"] = path;
    spdlog::info("mesh: {} vertices, {} triangles -> {}", vertices, triangles, path);
  }
  if (options.render_views > 0 && !trajectory.empty()) {
    RaycastOptions ro;
    ro.colour = true;
    ro.max_depth = options.raycast_max_depth;
    nlohmann::json views = nlohmann::json::array();
    const int n = options.render_views;
    for (int k = 0; k < n; ++k) {
      // Poses spread over the run; the map's active region follows the camera, so late views are the fullest.
      const std::size_t i = n == 1 ? trajectory.size() - 1 : (trajectory.size() - 1) * std::size_t(k) / std::size_t(n - 1);
      const RaycastResult r = volume.raycast(camera.ideal(), trajectory[i].T_world_cam, ro);
      const std::string path = (fs::path(out_dir) / fmt::format("view_{}.png", k)).string();
      writeColour(path, shadeRaycast(r));
      views.push_back(path);
    }
    report["outputs"]["views"] = views;
  }
  report["map"] = map;
}

}  // namespace rgbdslam
