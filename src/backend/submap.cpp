#include "rgbdslam/backend/submap.h"

#include <algorithm>

#include <cmath>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"
#include "rgbdslam/core/voxel_key.h"

namespace rgbdslam {

VoxelGridCloud::VoxelGridCloud(double voxel_size) : voxel_(voxel_size) {
  if (!(voxel_size > 0) || !std::isfinite(voxel_size)) fail("voxel size must be > 0 (got {})", voxel_size);
}

void VoxelGridCloud::add(const Eigen::Vector3d& p, const Rgb8* colour) {
  if (!p.allFinite()) return;
  const auto [it, inserted] = index_.try_emplace(voxelKey(p, 1.0 / voxel_), std::uint32_t(cells_.size()));
  if (inserted) cells_.emplace_back();
  Cell& c = cells_[it->second];
  c.sum += p;
  ++c.count;
  if (colour) {
    c.colour_sum += Eigen::Vector3f(colour->r, colour->g, colour->b);
    ++c.colour_count;
  }
}

void VoxelGridCloud::appendTo(const Eigen::Isometry3d& T, PointCloud& out, bool with_colour) const {
  out.points.reserve(out.points.size() + cells_.size());
  for (const Cell& c : cells_) {
    out.points.push_back((T * (c.sum / double(c.count))).cast<float>());
    if (!with_colour) continue;
    const Eigen::Vector3f m = c.colour_count ? Eigen::Vector3f(c.colour_sum / float(c.colour_count))
                                             : Eigen::Vector3f(128, 128, 128);
    out.colours.push_back({std::uint8_t(std::lround(m.x())), std::uint8_t(std::lround(m.y())),
                           std::uint8_t(std::lround(m.z()))});
  }
}

std::size_t VoxelGridCloud::memoryBytes() const {
  return cells_.capacity() * sizeof(Cell) + index_.size() * (sizeof(std::uint64_t) + sizeof(std::uint32_t) + 16) +
         index_.bucket_count() * sizeof(void*);
}

PointCloud voxelDownsample(const PointCloud& cloud, double voxel_size) {
  if (!(voxel_size > 0) || !std::isfinite(voxel_size)) fail("voxel size must be > 0 (got {})", voxel_size);
  const bool colour = cloud.colours.size() == cloud.points.size() && !cloud.points.empty();
  const bool normals = cloud.normals.size() == cloud.points.size() && !cloud.points.empty();
  // Sorted (cell, point) pairs instead of a hash map of accumulators: 16 bytes per point rather than ~120 per
  // cell, for the run's final cloud of ~10^6 points (issue 13, bounded memory). Cells come out in the order of
  // their first point and each cell sums its points in input order, so the result is what a hash map of
  // accumulators gives.
  struct Entry {
    std::uint64_t key;
    std::uint32_t point;
  };
  std::vector<Entry> entries;
  entries.reserve(cloud.points.size());
  const double inv = 1.0 / voxel_size;
  for (std::size_t i = 0; i < cloud.points.size(); ++i) {
    const Eigen::Vector3d p = cloud.points[i].cast<double>();
    if (p.allFinite()) entries.push_back({voxelKey(p, inv), std::uint32_t(i)});
  }
  std::sort(entries.begin(), entries.end(),
            [](const Entry& a, const Entry& b) { return a.key != b.key ? a.key < b.key : a.point < b.point; });
  // Runs of one cell, ordered by their first point.
  std::vector<std::pair<std::uint32_t, std::uint32_t>> runs;  // (first point, index of the run's first entry)
  for (std::size_t e = 0; e < entries.size(); ++e)
    if (e == 0 || entries[e].key != entries[e - 1].key) runs.emplace_back(entries[e].point, std::uint32_t(e));
  std::vector<std::uint32_t> run_end(runs.size());
  for (std::size_t r = 0; r < runs.size(); ++r)
    run_end[r] = r + 1 < runs.size() ? runs[r + 1].second : std::uint32_t(entries.size());
  std::vector<std::uint32_t> order(runs.size());
  for (std::size_t r = 0; r < order.size(); ++r) order[r] = std::uint32_t(r);
  std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) { return runs[a].first < runs[b].first; });
  PointCloud out;
  out.points.reserve(runs.size());
  if (colour) out.colours.reserve(runs.size());
  if (normals) out.normals.reserve(runs.size());
  for (const std::uint32_t r : order) {
    VoxelCellSum cell;
    for (std::uint32_t e = runs[r].second; e < run_end[r]; ++e) {
      const std::uint32_t i = entries[e].point;
      cell.add(cloud.points[i].cast<double>(), colour ? &cloud.colours[i] : nullptr,
               normals ? &cloud.normals[i] : nullptr);
    }
    cell.appendTo(out.points, colour ? &out.colours : nullptr, normals ? &out.normals : nullptr);
  }
  return out;
}

void validate(const PointCloudModelOptions& o) {
  if (!(o.voxel_size > 0)) fail("backend.cloud_voxel must be > 0 (got {})", o.voxel_size);
  if (o.stride < 1) fail("backend.cloud_stride must be >= 1 (got {})", o.stride);
  if (!(o.min_depth >= 0) || !(o.max_depth > o.min_depth))
    fail("backend cloud depth range [{}, {}] is invalid", o.min_depth, o.max_depth);
}

PointCloudSubmapModel::PointCloudSubmapModel(const PinholeCamera& camera, const PointCloudModelOptions& options)
    : camera_(camera.ideal()), options_(options), grid_(options.voxel_size) {
  validate(options);
}

void PointCloudSubmapModel::integrate(const RgbdFrame& frame, const Eigen::Isometry3d& T_submap_cam) {
  const DepthImage& depth = frame.depth;
  if (depth.width() != camera_.width || depth.height() != camera_.height)
    fail("sub-map model: depth image {}x{} does not match the camera {}x{}", depth.width(), depth.height(),
         camera_.width, camera_.height);
  const bool colour = !frame.colour.empty() && frame.colour.width() == depth.width() &&
                      frame.colour.height() == depth.height();
  has_colour_ = has_colour_ || colour;
  for (int v = 0; v < depth.height(); v += options_.stride)
    for (int u = 0; u < depth.width(); u += options_.stride) {
      const float z = depth(u, v);
      if (!(z >= options_.min_depth && z <= options_.max_depth)) continue;
      grid_.add(T_submap_cam * camera_.backproject(u, v, z), colour ? &frame.colour(u, v) : nullptr);
    }
}

void PointCloudSubmapModel::appendCloud(const Eigen::Isometry3d& T_world_submap, PointCloud& out) const {
  // A cloud either carries a colour for every point or none: colour only when `out` agrees.
  const bool with_colour = has_colour_ && out.colours.size() == out.points.size();
  grid_.appendTo(T_world_submap, out, with_colour);
  if (!with_colour) out.colours.clear();
}

SubmapModelFactory pointCloudModelFactory(const PointCloudModelOptions& options) {
  validate(options);
  return [options](const PinholeCamera& camera) { return std::make_unique<PointCloudSubmapModel>(camera, options); };
}

std::string toString(SubmapModelKind kind) { return kind == SubmapModelKind::Tsdf ? "tsdf" : "point-cloud"; }

SubmapModelKind parseSubmapModelKind(const std::string& name) {
  if (name == "tsdf") return SubmapModelKind::Tsdf;
  if (name == "point-cloud") return SubmapModelKind::PointCloud;
  fail("backend.submap_model must be tsdf or point-cloud (got '{}')", name);
}

bool submapLimitReached(const Eigen::Isometry3d& T_submap_cam, double max_translation, double max_rotation_rad) {
  return T_submap_cam.translation().norm() > max_translation || so3::angle(T_submap_cam.linear()) > max_rotation_rad;
}

}  // namespace rgbdslam
