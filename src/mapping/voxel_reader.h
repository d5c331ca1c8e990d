#pragma once
// Voxel reads for the ray caster: the last block found is cached, since consecutive samples of a ray and the
// corners of one trilinear cell almost always share it.
#include <Eigen/Core>
#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdint>
#include <vector>

#include "mapping/raycast_kernels.h"
#include "rgbdslam/core/fast_floor.h"
#include "rgbdslam/mapping/tsdf_volume.h"
#include "volume_storage.h"

namespace rgbdslam {

/// Block lookup through the active hash table: any extent, a hash and a probe per lookup.
class HashBlockLookup {
 public:
  HashBlockLookup(const BlockHashTable& table, const TsdfVolume::Pool& pool) : table_(table), pool_(pool) {}
  const VoxelBlock* find(const BlockCoord& b) const {
    const std::int32_t slot = table_.find(b);
    return slot == BlockHashTable::kNotFound ? nullptr : &pool_.block(slot);
  }
  bool allocated(const BlockCoord& b) const { return table_.find(b) != BlockHashTable::kNotFound; }

 private:
  const BlockHashTable& table_;
  const TsdfVolume::Pool& pool_;
};

/// Block lookup through a dense grid of block pointers over the bounding box of the active blocks, built once
/// per ray cast: a bounds check and one load instead of a hash, a probe and the pool's chunk table. A ray's
/// march is a chain of dependent lookups, so their latency is the ray cast's cost (InfiniTAM's CPU ray caster
/// keeps a per-ray block cache for the same reason). The active region is bounded by the swapping policy, so
/// the grid stays small (7k active blocks on fr1/rpy: a few hundred KiB).
class DenseBlockLookup {
 public:
  /// Builds the grid; false (and the caller keeps hashing) when the bounding box holds more than `max_cells`.
  /// With `with_ids`, also the grid of block ids for the vector march (raycast_kernels::MarchGrid), when the
  /// blocks lie close enough together for 32-bit voxel word indices (hasIds()).
  bool build(const TsdfVolume::Pool& pool, std::size_t max_cells, bool with_ids = false) {
    const int slots = int(pool.capacity());
    BlockCoord lo = BlockCoord::Constant(INT_MAX), hi = BlockCoord::Constant(INT_MIN);
    std::uintptr_t lowest = UINTPTR_MAX, highest = 0;  // the active blocks' addresses, for the ids
    bool any = false, aligned = true;
    for (int s = 0; s < slots; ++s)
      if (pool.tier[s] == TsdfVolume::Pool::kActive) {
        lo = lo.cwiseMin(pool.coord[s]);
        hi = hi.cwiseMax(pool.coord[s]);
        const std::uintptr_t at = std::uintptr_t(&pool.block(s));
        lowest = std::min(lowest, at), highest = std::max(highest, at);
        aligned = aligned && at % sizeof(VoxelBlock) == 0;
        any = true;
      }
    if (!any) lo = hi = BlockCoord::Zero();
    const Eigen::Vector3d dims = (hi.cast<double>() - lo.cast<double>()).array() + 1.0;
    if (dims.prod() > double(max_cells)) return false;
    origin_ = lo;
    nx_ = unsigned(dims.x()), ny_ = unsigned(dims.y()), nz_ = unsigned(dims.z());
    const std::size_t cells = std::size_t(nx_) * ny_ * nz_;
    cells_.assign(cells, nullptr);
    allocated_.assign((cells + 63) / 64, 0);
    // Block ids relative to the lowest block's address: blocks are 4 KiB apart within 2 MiB regions, so ids are
    // exact; none (the per-ray march is used) when the blocks span more than 2^21 blocks (8 GiB) of addresses or
    // a block is not 4 KiB-aligned.
    static_assert(sizeof(VoxelBlock) == 4096 && raycast_kernels::kWordsPerBlock * 4 == sizeof(VoxelBlock));
    has_ids_ = with_ids && any && aligned && (highest - lowest) / sizeof(VoxelBlock) < (std::uintptr_t(1) << 21);
    if (has_ids_) ids_.assign(cells, -1);
    base_ = has_ids_ ? reinterpret_cast<const VoxelBlock*>(lowest) : nullptr;
    if (any)
      for (int s = 0; s < slots; ++s)
        if (pool.tier[s] == TsdfVolume::Pool::kActive) {
          const BlockCoord c = pool.coord[s] - origin_;
          const std::size_t i = (std::size_t(c.z()) * ny_ + unsigned(c.y())) * nx_ + unsigned(c.x());
          cells_[i] = &pool.block(s);
          allocated_[i / 64] |= std::uint64_t(1) << (i % 64);
          if (has_ids_) ids_[i] = std::int32_t((std::uintptr_t(cells_[i]) - lowest) / sizeof(VoxelBlock));
        }
    return true;
  }
  /// The grid for raycast_kernels::marchStep (origin in voxel units left to the caller); needs hasIds().
  bool hasIds() const { return has_ids_; }
  raycast_kernels::MarchGrid marchGrid() const {
    raycast_kernels::MarchGrid g;
    g.ids = ids_.data();
    g.ox = origin_.x(), g.oy = origin_.y(), g.oz = origin_.z();
    g.nx = nx_, g.ny = ny_, g.nz = nz_;
    g.words = reinterpret_cast<const std::uint32_t*>(base_);
    return g;
  }
  const VoxelBlock* find(const BlockCoord& b) const {
    const std::size_t i = cell(b);
    return i == kOutside ? nullptr : cells_[i];
  }
  /// Whether find(b) is not null, from a bit per cell: 1/64 of the pointer grid, so it stays in the L1 cache
  /// while a ray crosses free space.
  bool allocated(const BlockCoord& b) const {
    const std::size_t i = cell(b);
    return i != kOutside && ((allocated_[i / 64] >> (i % 64)) & 1);
  }

 private:
  static constexpr std::size_t kOutside = ~std::size_t(0);
  std::size_t cell(const BlockCoord& b) const {
    // Unsigned wrap-around folds the lower bounds into the upper ones.
    const unsigned x = unsigned(b.x() - origin_.x()), y = unsigned(b.y() - origin_.y()), z = unsigned(b.z() - origin_.z());
    if (x >= nx_ || y >= ny_ || z >= nz_) return kOutside;
    return (std::size_t(z) * ny_ + y) * nx_ + x;
  }
  BlockCoord origin_ = BlockCoord::Zero();
  unsigned nx_ = 0, ny_ = 0, nz_ = 0;
  std::vector<const VoxelBlock*> cells_;
  std::vector<std::uint64_t> allocated_;  ///< bit i: cells_[i] is not null
  bool has_ids_ = false;
  std::vector<std::int32_t> ids_;     ///< with hasIds(): cells_[i] - base_, or -1
  const VoxelBlock* base_ = nullptr;
};

/// Voxel reads through `Lookup` (HashBlockLookup or DenseBlockLookup): both give the same blocks, so a ray cast
/// through either is bit-identical.
template <class Lookup>
class BasicVoxelReader {
 public:
  explicit BasicVoxelReader(const Lookup& lookup) : lookup_(lookup) {}
  /// Block holding global voxel (x, y, z), nullptr when unallocated (C++20: >> is an arithmetic shift).
  const VoxelBlock* block(int x, int y, int z) {
    const BlockCoord b(x >> 3, y >> 3, z >> 3);
    if (b != cached_) {
      cached_ = b;
      block_ = lookup_.find(b);
    }
    return block_;
  }
  /// Whether global voxel (x, y, z) lies in an allocated block; the block cache is left as it is.
  bool allocated(int x, int y, int z) const { return lookup_.allocated(BlockCoord(x >> 3, y >> 3, z >> 3)); }
  const Voxel* voxel(int x, int y, int z) {
    const VoxelBlock* b = block(x, y, z);
    return b ? &b->voxels[VoxelBlock::index(x & 7, y & 7, z & 7)] : nullptr;
  }

  /// Trilinear TSDF (normalised) at g in voxel units; false when a corner is unallocated or unobserved.
  /// With `colour`, also the trilinear colour; with `gradient`, the trilinear field's gradient at g (per voxel).
  bool trilinear(const Eigen::Vector3f& g, float& sdf, Eigen::Vector3f* colour = nullptr,
                 Eigen::Vector3f* gradient = nullptr) {
    const int x0 = fastFloor(g.x()), y0 = fastFloor(g.y()), z0 = fastFloor(g.z());
    const float fx = float(x0), fy = float(y0), fz = float(z0);
    const float ax = g.x() - fx, ay = g.y() - fy, az = g.z() - fz;
    const Voxel* corner[8];
    if ((x0 & 7) < 7 && (y0 & 7) < 7 && (z0 & 7) < 7) {  // the whole cell lies in one block: one lookup
      const VoxelBlock* b = block(x0, y0, z0);
      if (!b) return false;
      const Voxel* v = &b->voxels[VoxelBlock::index(x0 & 7, y0 & 7, z0 & 7)];
      for (int i = 0; i < 8; ++i)
        corner[i] = v + (i & 1) + ((i >> 1) & 1) * kBlockSide + ((i >> 2) & 1) * kBlockSide * kBlockSide;
    } else {
      // The cell straddles block faces: each distinct block (2, 4 or 8 of them) is looked up once. Going corner
      // by corner through the one-block cache would alternate between blocks and hash every corner.
      const int cross = int((x0 & 7) == 7) | int((y0 & 7) == 7) << 1 | int((z0 & 7) == 7) << 2;
      const VoxelBlock* blocks[8] = {};
      for (int i = 0; i < 8; ++i) {
        const int x = x0 + (i & 1), y = y0 + ((i >> 1) & 1), z = z0 + ((i >> 2) & 1);
        const VoxelBlock*& b = blocks[i & cross];
        if (!b && !(b = block(x, y, z))) return false;
        corner[i] = &b->voxels[VoxelBlock::index(x & 7, y & 7, z & 7)];
      }
    }
    float s = 0.0f;
    Eigen::Vector3f c = Eigen::Vector3f::Zero();
    for (int i = 0; i < 8; ++i) {
      if (corner[i]->weight == 0) return false;
      const float w = ((i & 1) ? ax : 1.0f - ax) * (((i >> 1) & 1) ? ay : 1.0f - ay) * (((i >> 2) & 1) ? az : 1.0f - az);
      s += w * corner[i]->tsdf;
      if (colour) c += w * Eigen::Vector3f(corner[i]->colour.r, corner[i]->colour.g, corner[i]->colour.b);
    }
    sdf = s;
    if (colour) *colour = c;
    if (gradient) {
      // d/dax of the trilinear weights: the x-factor becomes -1 or +1 (likewise for y and z).
      Eigen::Vector3f d = Eigen::Vector3f::Zero();
      for (int i = 0; i < 8; ++i) {
        const float wx = (i & 1) ? ax : 1.0f - ax, wy = ((i >> 1) & 1) ? ay : 1.0f - ay, wz = ((i >> 2) & 1) ? az : 1.0f - az;
        const float sx = (i & 1) ? 1.0f : -1.0f, sy = ((i >> 1) & 1) ? 1.0f : -1.0f, sz = ((i >> 2) & 1) ? 1.0f : -1.0f;
        const float t = corner[i]->tsdf;
        d += t * Eigen::Vector3f(sx * wy * wz, wx * sy * wz, wx * wy * sz);
      }
      *gradient = d;
    }
    return true;
  }

 private:
  const Lookup& lookup_;
  BlockCoord cached_{INT_MIN, INT_MIN, INT_MIN};
  const VoxelBlock* block_ = nullptr;
};

}  // namespace rgbdslam
