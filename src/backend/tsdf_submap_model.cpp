#include "rgbdslam/backend/tsdf_submap_model.h"

#include "rgbdslam/core/error.h"

namespace rgbdslam {

TsdfSubmapModel::TsdfSubmapModel(const PinholeCamera& camera, const TsdfSubmapOptions& options)
    : camera_(camera.ideal()), options_(options), volume_(std::make_unique<TsdfVolume>(options.volume)) {
  if (!camera_.valid()) fail("TSDF sub-map model: invalid camera {}x{}", camera_.width, camera_.height);
}

void TsdfSubmapModel::integrate(const RgbdFrame& frame, const Eigen::Isometry3d& T_submap_cam) {
  if (closed_) fail("TSDF sub-map model: integrate() after the sub-map was closed");
  const DepthImage& depth = frame.depth;
  if (depth.width() != camera_.width || depth.height() != camera_.height)
    fail("TSDF sub-map model: depth image {}x{} does not match the camera {}x{}", depth.width(), depth.height(),
         camera_.width, camera_.height);
  const bool colour = options_.volume.integrate_colour && !frame.colour.empty() &&
                      frame.colour.width() == depth.width() && frame.colour.height() == depth.height();
  volume_->integrate(depth, colour ? frame.colour : ColourImage{}, camera_, T_submap_cam);
}


void TsdfSubmapModel::appendCloud(const Eigen::Isometry3d& T_world_submap, PointCloud& out) const {
  TriangleMesh mesh = volume_->extractMesh();
  const PointCloud local = meshVertexCloud(mesh);
  if (closed_) {
    // The volume no longer changes: the next appendMesh can reuse this extraction.
    const std::lock_guard lock(cache_mutex_);
    cached_mesh_ = std::move(mesh);
  }
  if (local.points.empty()) return;
  // Colours / normals only while every point of `out` has them (a cloud has one per point or none).
  const bool colour = out.colours.size() == out.points.size();
  const bool normals = out.normals.size() == out.points.size();
  const Eigen::Isometry3f T = T_world_submap.cast<float>();
  out.points.reserve(out.points.size() + local.points.size());
  for (const Eigen::Vector3f& p : local.points) out.points.push_back(T * p);
  if (colour) out.colours.insert(out.colours.end(), local.colours.begin(), local.colours.end());
  else out.colours.clear();
  if (normals) {
    out.normals.reserve(out.points.size());
    for (const Eigen::Vector3f& n : local.normals) out.normals.push_back(T.linear() * n);
  } else {
    out.normals.clear();
  }
}

bool TsdfSubmapModel::appendMesh(const Eigen::Isometry3d& T_world_submap, TriangleMesh& out) const {
  std::optional<TriangleMesh> cached;
  {
    const std::lock_guard lock(cache_mutex_);
    cached.swap(cached_mesh_);
  }
  const TriangleMesh local = cached ? std::move(*cached) : volume_->extractMesh();
  if (local.vertices.empty()) return true;
  const bool colour = out.colours.size() == out.vertices.size();
  const int offset = int(out.vertices.size());
  const Eigen::Isometry3f T = T_world_submap.cast<float>();
  out.vertices.reserve(out.vertices.size() + local.vertices.size());
  for (const Eigen::Vector3f& p : local.vertices) out.vertices.push_back(T * p);
  if (colour) out.colours.insert(out.colours.end(), local.colours.begin(), local.colours.end());
  else out.colours.clear();
  out.triangles.reserve(out.triangles.size() + local.triangles.size());
  for (const auto& t : local.triangles) out.triangles.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
  return true;
}

std::size_t TsdfSubmapModel::memoryBytes() const { return volume_->stats().ram_bytes; }

void TsdfSubmapModel::onClosed() {
  closed_ = true;
  if (options_.swap_out_on_close) volume_->swapOutAll(BlockTier::Disk);
}

SubmapModelFactory tsdfModelFactory(const TsdfSubmapOptions& options) {
  const TsdfVolume check(options.volume);  // throws for invalid options now rather than at the first sub-map
  return [options](const PinholeCamera& camera) { return std::make_unique<TsdfSubmapModel>(camera, options); };
}

}  // namespace rgbdslam
