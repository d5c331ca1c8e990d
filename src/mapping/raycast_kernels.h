#pragma once
// The ray cast's march (KinectFusion Sect. 3.4) and the Newton refinement of its crossings for a set of rays at
// once, on plain data: the dense block grid as block ids and the voxels as 32-bit words from one base
// (InfiniTAM's Shared/ pattern, issue 13). raycast.cpp keeps the rays' set-up, the rare walk back and bracketed
// search, and the output; raycast_simd.cpp has the Highway versions, bit-identical to the scalar ones here (same
// operations, same order, no FMA contraction), which are in turn the per-ray caster's (raycast.cpp, voxel_reader.h).
//
// A ray's march is a chain of dependent voxel reads whose length is set by the last read, so the scalar caster
// loses most of its time between them (branches that do not predict, one read in flight per ray). Here each
// vector lane is a ray: the lanes' reads go out together as one gather, with no branch per ray.
#include <cmath>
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
  static constexpr int kLanes = 64;
  alignas(64) float z[kLanes], z_end[kLanes], block_dz[kLanes], mu_dz[kLanes], voxel_dz[kLanes];
  alignas(64) float prev_z[kLanes], prev_sdf[kLanes], sdf[kLanes];
  alignas(64) float dir_x[kLanes], dir_y[kLanes], dir_z[kLanes];  ///< direction in voxel units per unit z
  alignas(64) std::int32_t step[kLanes], prev_valid[kLanes], state[kLanes];
  /// Set by every march step: bit k where lane k's step ended its march (Hit, Miss or Behind), so that the caller
  /// visits only those lanes; `marching`: 1 while a lane is still On.
  std::uint64_t finished = 0;
  std::int32_t marching = 0;
};
static_assert(MarchLanes::kLanes <= 64, "MarchLanes::finished has a bit per lane");

/// finished and marching from the lanes' states after a step (the scalar step's; the vector one computes the same).
inline void summariseLanes(MarchLanes& l) {
  l.finished = 0, l.marching = 0;
  for (int k = 0; k < MarchLanes::kLanes; ++k) {
    if (l.state[k] == kOn) l.marching = 1;
    else if (l.state[k] != kIdle) l.finished |= std::uint64_t(1) << k;
  }
}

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
  summariseLanes(l);
}

/// The same, vectorised over lanes (dispatched; the scalar one under RGBDSLAM_SIMD=scalar). Bit-identical.
void marchStep(const MarchGrid& g, MarchLanes& l);

/// Trilinear TSDF at p (voxel units) from the grid, as BasicVoxelReader::trilinear (voxel_reader.h) computes it:
/// false when a corner's block is missing or a corner is unobserved; with `colour` / `gradient` (3 floats each)
/// also the trilinear colour and the field's gradient (per voxel).
inline bool trilinearScalar(const MarchGrid& g, const float p[3], float& sdf, float* colour, float* gradient) {
  const int x0 = fastFloor(p[0]), y0 = fastFloor(p[1]), z0 = fastFloor(p[2]);
  const float ax = p[0] - float(x0), ay = p[1] - float(y0), az = p[2] - float(z0);
  std::uint32_t tsdf_bits[8], meta[8];
  for (int i = 0; i < 8; ++i) {
    const int x = x0 + (i & 1), y = y0 + ((i >> 1) & 1), z = z0 + ((i >> 2) & 1);
    const std::int32_t id = blockId(g, x, y, z);
    if (id < 0) return false;
    const std::int32_t word = id * kWordsPerBlock + 2 * (((z & 7) * kBlockSide + (y & 7)) * kBlockSide + (x & 7));
    tsdf_bits[i] = g.words[word], meta[i] = g.words[word + 1];
    if ((meta[i] & 0xFFu) == 0) return false;
  }
  float s = 0.0f, c[3] = {0.0f, 0.0f, 0.0f}, d[3] = {0.0f, 0.0f, 0.0f};
  for (int i = 0; i < 8; ++i) {
    float t;
    __builtin_memcpy(&t, &tsdf_bits[i], sizeof(t));
    const float wx = (i & 1) ? ax : 1.0f - ax, wy = ((i >> 1) & 1) ? ay : 1.0f - ay, wz = ((i >> 2) & 1) ? az : 1.0f - az;
    const float w = wx * wy * wz;
    s += w * t;
    for (int ch = 0; ch < 3; ++ch) c[ch] += w * float((meta[i] >> (8 * ch + 8)) & 0xFFu);
    const float sx = (i & 1) ? 1.0f : -1.0f, sy = ((i >> 1) & 1) ? 1.0f : -1.0f, sz = ((i >> 2) & 1) ? 1.0f : -1.0f;
    d[0] += t * (sx * wy * wz), d[1] += t * (wx * sy * wz), d[2] += t * (wx * wy * sz);
  }
  sdf = s;
  if (colour)
    for (int ch = 0; ch < 3; ++ch) colour[ch] = c[ch];
  if (gradient)
    for (int a = 0; a < 3; ++a) gradient[a] = d[a];
  return true;
}

/// The refined crossings of the Hit lanes: zs (the depth along z) and, with colour, the trilinear colour there;
/// done[k] = 0 where the Newton refinement does not apply and the caller's bracketed search must run.
struct RefinedLanes {
  static constexpr int kLanes = MarchLanes::kLanes;
  alignas(64) float zs[kLanes], r[kLanes], g[kLanes], b[kLanes];
  alignas(64) std::int32_t done[kLanes];
};

/// Lane k's crossing: false position on the march's two samples, then a Newton step on the trilinear field
/// (and a second one after a step of over half a voxel); raycast.cpp's finish(), whose first part this is.
inline void refineLaneScalar(const MarchGrid& g, const MarchLanes& l, bool want_colour, RefinedLanes& o, int k) {
  o.done[k] = 0;
  if (l.state[k] != kHit) return;
  const float dir[3] = {l.dir_x[k], l.dir_y[k], l.dir_z[k]};
  const auto at = [&](float zz, float p[3]) {
    for (int a = 0; a < 3; ++a) p[a] = g.origin[a] + dir[a] * zz;
  };
  float zs = l.prev_z[k] + (l.z[k] - l.prev_z[k]) * l.prev_sdf[k] / (l.prev_sdf[k] - l.sdf[k]);
  float ss = 0.0f, c[3] = {0.0f, 0.0f, 0.0f}, gradient[3], p[3];
  at(zs, p);
  if (!trilinearScalar(g, p, ss, want_colour ? c : nullptr, gradient)) return;
  const float slope = gradient[0] * dir[0] + (gradient[1] * dir[1] + gradient[2] * dir[2]);  // Eigen's dot
  const float dz = ss / slope;
  const float voxel_dz = l.voxel_dz[k];
  if (!(slope < 0.0f && std::abs(dz) <= voxel_dz)) return;
  zs -= dz;
  float g2[3];
  at(zs, p);
  if (std::abs(dz) > 0.5f * voxel_dz && trilinearScalar(g, p, ss, nullptr, g2)) {
    const float slope2 = g2[0] * dir[0] + (g2[1] * dir[1] + g2[2] * dir[2]), dz2 = ss / slope2;
    if (slope2 < 0.0f && std::abs(dz2) <= voxel_dz) zs -= dz2;
  }
  o.zs[k] = zs, o.r[k] = c[0], o.g[k] = c[1], o.b[k] = c[2];
  o.done[k] = 1;
}

inline void refineHitsScalar(const MarchGrid& g, const MarchLanes& l, bool want_colour, RefinedLanes& o) {
  for (int k = 0; k < MarchLanes::kLanes; ++k) refineLaneScalar(g, l, want_colour, o, k);
}

/// The same, vectorised over lanes (dispatched). Bit-identical.
void refineHits(const MarchGrid& g, const MarchLanes& l, bool want_colour, RefinedLanes& o);

std::string target();

}  // namespace rgbdslam::raycast_kernels
