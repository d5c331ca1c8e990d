#include "rgbdslam/backend/tsdf_submap_model.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <set>
#include <unordered_map>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"
#include "rgbdslam/mapping/block_hash.h"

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
  volume_->integrate(depth, colour ? frame.colour : ColourImage{}, camera_, T_submap_volume_.inverse() * T_submap_cam);
}

void TsdfSubmapModel::setVolumePose(const Eigen::Isometry3d& T_submap_volume) {
  if (volume_->integratedFrames() > 0 || !volume_->blockCoords().empty())
    fail("TSDF sub-map model: setVolumePose() after the volume has content");
  if (!T_submap_volume.matrix().allFinite()) fail("TSDF sub-map model: non-finite volume pose");
  T_submap_volume_ = T_submap_volume;
}

TsdfVolume& TsdfSubmapModel::openVolume() {
  if (closed_) fail("TSDF sub-map model: openVolume() after the sub-map was closed");
  return *volume_;
}

void TsdfSubmapModel::appendCloud(const Eigen::Isometry3d& T_world_submap, PointCloud& out) const {
  const Eigen::Isometry3d T_world_volume = T_world_submap * T_submap_volume_;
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
  const Eigen::Isometry3f T = T_world_volume.cast<float>();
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
  const Eigen::Isometry3f T = (T_world_submap * T_submap_volume_).cast<float>();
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

namespace {

struct CoordHash {
  std::size_t operator()(const BlockCoord& c) const {
    return std::size_t(c.x()) * 73856093u ^ std::size_t(c.y()) * 19349663u ^ std::size_t(c.z()) * 83492791u;
  }
};

inline int floorDiv(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

/// Within this fraction of a voxel of a grid plane a resampling position is taken to lie on it (10 um at 1 cm).
constexpr float kOnGrid = 1e-3f;

}  // namespace

std::size_t fuseVolumeInto(const TsdfVolume& sub, const Eigen::Isometry3d& T_world_sub, TsdfVolume& global) {
  const float vs = sub.options().voxel_size;
  if (std::abs(vs - global.options().voxel_size) > 1e-7f || std::abs(sub.options().truncation - global.options().truncation) > 1e-7f)
    fail("fuseVolumeInto: voxel size / truncation differ ({} / {} vs {} / {})", vs, sub.options().truncation,
         global.options().voxel_size, global.options().truncation);
  // The sub-map's blocks in place, not copied (the sub-map does not change meanwhile): in RAM, or in its swap
  // file mapped read-only (a closed sub-map was swapped out whole).
  std::unordered_map<BlockCoord, const VoxelBlock*, CoordHash> local;
  const TsdfVolume::SwappedBlocks on_disk = sub.swappedBlocks();
  {
    const std::vector<BlockCoord> coords = sub.blockCoords();
    local.reserve(coords.size());
    for (const auto& [c, b] : on_disk.blocks) local.emplace(c, b);
    for (const BlockCoord& c : coords)
      if (const VoxelBlock* b = sub.findBlockInRam(c)) local.emplace(c, b);
  }
  if (local.empty()) return 0;
  // The global blocks the mapped sub-map blocks overlap (each block's 8 corners, bounding box).
  const Eigen::Isometry3f T_ws = T_world_sub.cast<float>(), T_sw = T_world_sub.inverse().cast<float>();
  const float bs = vs * kBlockSide;
  std::set<BlockCoord, BlockCoordLess> targets;
  for (const auto& entry : local) {
    const BlockCoord& c = entry.first;
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(1e30f), hi = -lo;
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3f corner = (c.cast<float>() + Eigen::Vector3f(k & 1, (k >> 1) & 1, (k >> 2) & 1)) * bs;
      const Eigen::Vector3f w = T_ws * corner;
      lo = lo.cwiseMin(w), hi = hi.cwiseMax(w);
    }
    const Eigen::Vector3i a = (lo / bs).array().floor().cast<int>(), b = (hi / bs).array().floor().cast<int>();
    for (int z = a.z(); z <= b.z(); ++z)
      for (int y = a.y(); y <= b.y(); ++y)
        for (int x = a.x(); x <= b.x(); ++x) targets.insert(BlockCoord(x, y, z));
  }
  const std::vector<BlockCoord> order(targets.begin(), targets.end());
  std::set<BlockCoord, BlockCoordLess>().swap(targets);
  // Resample per global block in parallel (into scratch blocks), merge serially, a batch of blocks at a time: the
  // scratch is 4 MiB instead of one block per target (the rotated bounding boxes cover 2-3x the sub-map's blocks,
  // which made the fusion at the end of a run its memory peak). Same blocks in the same order: the same map.
  constexpr std::size_t kBatch = 1024;
  std::vector<VoxelBlock> samples(std::min(kBatch, order.size()));
  std::vector<char> any(samples.size(), 0);
  std::vector<VoxelBlock*> targets_of_batch(samples.size(), nullptr);
  const int max_weight = global.options().max_weight;
  std::size_t updated = 0;
  for (std::size_t first = 0; first < order.size(); first += kBatch) {
    const std::size_t count = std::min(kBatch, order.size() - first);
    std::fill(any.begin(), any.end(), 0);
    parallelFor(0, int(count), [&](int i) {
      VoxelBlock& out = samples[i];
      const BlockCoord& gc = order[first + i];
      const VoxelBlock* cached = nullptr;
      BlockCoord cached_coord(INT32_MIN, 0, 0);
      auto voxelAt = [&](int x, int y, int z) -> const Voxel* {
        const BlockCoord bc(floorDiv(x, kBlockSide), floorDiv(y, kBlockSide), floorDiv(z, kBlockSide));
        if (bc != cached_coord) {
          const auto it = local.find(bc);
          cached = it == local.end() ? nullptr : it->second;
          cached_coord = bc;
        }
        if (!cached) return nullptr;
        return &cached->voxels[VoxelBlock::index(x - bc.x() * kBlockSide, y - bc.y() * kBlockSide,
                                                 z - bc.z() * kBlockSide)];
      };
      // Half the targets (the rotated bounding boxes) overlap no sub-map block at all: their samples' corners,
      // within a voxel of the transformed block corners' box, fall in no block the sub-map has. Those are skipped
      // whole (their voxels would all come out unobserved).
      {
        Eigen::Vector3f lo = Eigen::Vector3f::Constant(1e30f), hi = -lo;
        for (int k = 0; k < 8; ++k) {
          const Eigen::Vector3i corner =
              gc * kBlockSide + Eigen::Vector3i(k & 1, (k >> 1) & 1, k >> 2) * (kBlockSide - 1);
          const Eigen::Vector3f g = (T_sw * (corner.cast<float>() * vs)) / vs;
          lo = lo.cwiseMin(g), hi = hi.cwiseMax(g);
        }
        const Eigen::Vector3i a = lo.array().floor().cast<int>() - 1, b = hi.array().floor().cast<int>() + 2;
        bool overlaps = false;
        for (int bz = floorDiv(a.z(), kBlockSide); bz <= floorDiv(b.z(), kBlockSide) && !overlaps; ++bz)
          for (int by = floorDiv(a.y(), kBlockSide); by <= floorDiv(b.y(), kBlockSide) && !overlaps; ++by)
            for (int bx = floorDiv(a.x(), kBlockSide); bx <= floorDiv(b.x(), kBlockSide) && !overlaps; ++bx)
              overlaps = local.count(BlockCoord(bx, by, bz)) > 0;
        if (!overlaps) return;
      }
      for (int z = 0; z < kBlockSide; ++z)
        for (int y = 0; y < kBlockSide; ++y)
          for (int x = 0; x < kBlockSide; ++x) {
            Voxel& o = out.voxels[VoxelBlock::index(x, y, z)];
            o = Voxel{};
            const Eigen::Vector3f p_world = (gc * kBlockSide + Eigen::Vector3i(x, y, z)).cast<float>() * vs;
            const Eigen::Vector3f g = (T_sw * p_world) / vs;
            Eigen::Vector3i i0 = g.array().floor().cast<int>();
            Eigen::Vector3f f = g - i0.cast<float>();
            // A sample on a sub-map voxel (to float rounding: a sub-map laid on the world grid whose pose the graph
            // did not move) is that voxel: the corners of zero weight need not be observed, or the band's edge
            // voxels, whose outer neighbours are unobserved, would be lost.
            std::array<int, 3> corners{2, 2, 2};  // per axis: 1 = the sample is on a grid plane
            for (int a = 0; a < 3; ++a) {
              if (f[a] < kOnGrid) {
                f[a] = 0, corners[a] = 1;
              } else if (f[a] > 1.0f - kOnGrid) {
                f[a] = 0, ++i0[a], corners[a] = 1;
              }
            }
            float d = 0, r = 0, gg = 0, b = 0;
            int w = 255;
            bool ok = true;
            for (int k = 0; k < 8 && ok; ++k) {
              const int dx = k & 1, dy = (k >> 1) & 1, dz = (k >> 2) & 1;
              if (dx >= corners[0] || dy >= corners[1] || dz >= corners[2]) continue;
              const Voxel* v = voxelAt(i0.x() + dx, i0.y() + dy, i0.z() + dz);
              if (!v || v->weight == 0) {
                ok = false;
                break;
              }
              const float c = (dx ? f.x() : 1 - f.x()) * (dy ? f.y() : 1 - f.y()) * (dz ? f.z() : 1 - f.z());
              d += c * v->tsdf;
              r += c * v->colour.r, gg += c * v->colour.g, b += c * v->colour.b;
              w = std::min<int>(w, v->weight);
            }
            if (!ok) continue;
            o.tsdf = d;
            o.weight = std::uint8_t(w);
            o.colour = {std::uint8_t(std::lround(r)), std::uint8_t(std::lround(gg)), std::uint8_t(std::lround(b))};
            any[i] = 1;
          }
    });
    // The targets activated in order (the volume's tables), then merged in parallel: distinct blocks, whose
    // addresses stay put (the pool grows by whole chunks; only host-tier blocks are spilled to make room).
    for (std::size_t i = 0; i < count; ++i)
      targets_of_batch[i] = any[i] ? &global.activateBlock(order[first + i]) : nullptr;
    std::vector<std::size_t> updated_in(count, 0);
    parallelFor(0, int(count), [&](int i) {
      if (!targets_of_batch[i]) return;
      VoxelBlock& target = *targets_of_batch[i];
      std::size_t& block_updates = updated_in[i];
      for (int k = 0; k < kBlockVoxels; ++k) {
        const Voxel& s = samples[i].voxels[k];
        if (s.weight == 0) continue;
        Voxel& t = target.voxels[k];
        ++block_updates;
        if (t.weight == 0) {
          t = s;
          t.weight = std::uint8_t(std::min<int>(s.weight, max_weight));
          continue;
        }
        const float wt = t.weight, ws = s.weight, inv = 1.0f / (wt + ws);
        t.tsdf = (wt * t.tsdf + ws * s.tsdf) * inv;
        t.colour = {std::uint8_t((wt * t.colour.r + ws * s.colour.r) * inv + 0.5f),
                    std::uint8_t((wt * t.colour.g + ws * s.colour.g) * inv + 0.5f),
                    std::uint8_t((wt * t.colour.b + ws * s.colour.b) * inv + 0.5f)};
        t.weight = std::uint8_t(std::min<int>(int(wt + ws), max_weight));
      }
    }, 16);
    for (const std::size_t n : updated_in) updated += n;
  }
  return updated;
}

SubmapModelFactory tsdfModelFactory(const TsdfSubmapOptions& options) {
  const TsdfVolume check(options.volume);  // throws for invalid options now rather than at the first sub-map
  return [options](const PinholeCamera& camera) { return std::make_unique<TsdfSubmapModel>(camera, options); };
}

}  // namespace rgbdslam
