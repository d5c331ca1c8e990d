#pragma once
// One step of the ray cast's march (KinectFusion Sect. 3.4) for a set of rays at once, on plain data: the dense
// block grid as block ids and the voxels as 32-bit words from one base (InfiniTAM's Shared/ pattern, issue 13).
// raycast.cpp keeps the rays' set-up and the crossing's refinement; raycast_simd.cpp has the Highway version of
// the step, bit-identical to marchStepScalar here (same operations, same order, no FMA contraction).
//
// A ray's march is a chain of dependent voxel reads whose length is set by the last read, so the scalar caster
// loses most of its time between them (branches that do not predict, one read in flight per ray). Here each
// vector lane is a ray: the lanes' reads go out together as one gather, with no branch per ray.
#include <cstdint>
#include <string>

#include "rgbdslam/core/fast_floor.h"
#include "rgbdslam/mapping/tsdf_volume.h"

namespace rgbdslam::raycast_kernels {

/// The active blocks: a dense grid of block ids over their bounding box (-1: no block), and the voxel words
/// (two per voxel: the TSDF's bits, then weight | colour << 8) of block id b, voxel i at words[b * 1024 + 2 i].
struct MarchGrid {
  const std::int32_t* ids = nullptr;
  int ox = 0, oy = 0, oz = 0;  ///< block coordinates of cell (0, 0, 0)
  unsigned nx = 0, ny = 0, nz = 0;
  const std::uint32_t* words = nullptr;
  float origin[3] = {};  ///< the camera centre in voxel units
};

inline constexpr int kWordsPerBlock = 2 * kBlockVoxels;
inline constexpr int kMaxSteps = 2048;

/// What a lane holds: a ray on its way (On), one whose step found the crossing (Hit: prev_z / prev_sdf in front
/// of it, z / sdf behind), one out of range or steps (Miss), one whose step landed behind a surface within its
/// band without a sample in front (Behind: the caller walks back along it), or none (Idle).
enum LaneState : std::int32_t { kIdle = 0, kOn = 1, kHit = 2, kMiss = 3, kBehind = 4 };

/// The rays of the march, a lane each (structure of arrays; kLanes is a multiple of every vector length).
struct MarchLanes {
  static constexpr int kLanes = 32;
  alignas(64) float z[kLanes], z_end[kLanes], block_dz[kLanes], mu_dz[kLanes], voxel_dz[kLanes];
  alignas(64) float prev_z[kLanes], prev_sdf[kLanes], sdf[kLanes];
  alignas(64) float dir_x[kLanes], dir_y[kLanes], dir_z[kLanes];  ///< direction in voxel units per unit z
  alignas(64) std::int32_t step[kLanes], prev_valid[kLanes], state[kLanes];
};

/// The block id holding global voxel (x, y, z), -1 when there is none (C++20: >> is an arithmetic shift).
inline std::int32_t blockId(const MarchGrid& g, int x, int y, int z) {
  const unsigned bx = unsigned((x >> 3) - g.ox), by = unsigned((y >> 3) - g.oy), bz = unsigned((z >> 3) - g.oz);
  if (bx >= g.nx || by >= g.ny || bz >= g.nz) return -1;
  return g.ids[(bz * g.ny + by) * g.nx + bx];
}

/// One step of lane k if it is On: Sect. 3.4's stride by the stored distance in free space, a block's edge over
/// an unallocated block, a truncation distance over an unobserved voxel, a voxel inside or behind a surface.
inline void marchStepLane(const MarchGrid& g, MarchLanes& l, int k) {
  if (l.state[k] != kOn) return;
  if (!(l.step[k] < kMaxSteps && l.z[k] <= l.z_end[k])) {
    l.state[k] = kMiss;
    return;
  }
  ++l.step[k];
  const float z = l.z[k];
  const float gx = g.origin[0] + l.dir_x[k] * z, gy = g.origin[1] + l.dir_y[k] * z, gz = g.origin[2] + l.dir_z[k] * z;
  const int x = fastFloor(gx + 0.5f), y = fastFloor(gy + 0.5f), zi = fastFloor(gz + 0.5f);
  const std::int32_t id = blockId(g, x, y, zi);
  if (id < 0) {  // unallocated block: nothing within it
    l.prev_valid[k] = 0;
    l.z[k] = z + l.block_dz[k];
    return;
  }
  const std::int32_t word = id * kWordsPerBlock + 2 * (((zi & 7) * kBlockSide + (y & 7)) * kBlockSide + (x & 7));
  if ((g.words[word + 1] & 0xFFu) == 0) {  // unobserved voxel: treated as free space beyond mu (InfiniTAM)
    l.prev_valid[k] = 0;
    l.z[k] = z + l.mu_dz[k];
    return;
  }
  float sdf;
  static_assert(sizeof(sdf) == sizeof(std::uint32_t));
  __builtin_memcpy(&sdf, &g.words[word], sizeof(sdf));
  if (sdf < 0.0f) {
    if (l.prev_valid[k]) {
      l.sdf[k] = sdf;
      l.state[k] = kHit;
    } else if (sdf > -1.0f) {
      l.sdf[k] = sdf;
      l.state[k] = kBehind;
    } else {
      l.z[k] = z + l.voxel_dz[k];  // inside or behind a surface without a front crossing: keep looking
    }
    return;
  }
  l.prev_valid[k] = 1;
  l.prev_z[k] = z, l.prev_sdf[k] = sdf;
  const float stride = sdf * l.mu_dz[k];
  l.z[k] = z + (l.voxel_dz[k] < stride ? stride : l.voxel_dz[k]);  // std::max(voxel_dz, stride)
}

/// One step of every On lane, scalar: the reference of the vector kernel.
inline void marchStepScalar(const MarchGrid& g, MarchLanes& l) {
  for (int k = 0; k < MarchLanes::kLanes; ++k) marchStepLane(g, l, k);
}

/// The same, vectorised over lanes (dispatched; the scalar one under RGBDSLAM_SIMD=scalar). Bit-identical.
void marchStep(const MarchGrid& g, MarchLanes& l);

std::string target();

}  // namespace rgbdslam::raycast_kernels
