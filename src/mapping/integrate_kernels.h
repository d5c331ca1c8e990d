#pragma once
// The per-voxel body of TSDF integration (KinectFusion Eq. 9-13; InfiniTAM's Shared/ITMSceneReconstruction
// pattern) on plain data: the frame as pointers and sizes, one block's voxels and where they lie in the camera.
// tsdf_volume.cpp's CPU loop calls it per block; integrate_simd.cpp has the Highway version, tested against
// the scalar one here bit for bit.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "rgbdslam/mapping/tsdf_volume.h"

namespace rgbdslam::integrate_kernels {

/// What a block's update reads of the frame.
struct FrameView {
  const float* depth = nullptr;  ///< metres, w x h, row-major
  const Rgb8* colour = nullptr;  ///< registered colour, or nullptr (the colours stay as they are)
  int w = 0, h = 0;
  float fx = 0, fy = 0, cx = 0, cy = 0;
  float min_depth = 0, max_depth = 0;
  float mu = 0, inv_mu = 0;  ///< truncation distance and its inverse
  int max_weight = 1;
};

/// Camera-frame position of the block's voxel (0, 0, 0) and the steps of one voxel along its x, y, z.
struct BlockInCamera {
  float origin[3], step_x[3], step_y[3], step_z[3];
};

/// One voxel's running average (KinectFusion Eq. 11-13): the truncated distance `sdf` and, where `seen` is not
/// null, the colour, weight capped at max_weight.
inline void updateVoxel(Voxel& voxel, float sdf, const Rgb8* seen, int max_weight) {
  const int weight = voxel.weight;
  const float inv_new = 1.0f / float(weight + 1);
  voxel.tsdf = (voxel.tsdf * float(weight) + sdf) * inv_new;
  if (seen) {
    Rgb8& m = voxel.colour;
    m.r = std::uint8_t((float(m.r) * float(weight) + float(seen->r)) * inv_new + 0.5f);
    m.g = std::uint8_t((float(m.g) * float(weight) + float(seen->g)) * inv_new + 0.5f);
    m.b = std::uint8_t((float(m.b) * float(weight) + float(seen->b)) * inv_new + 0.5f);
  }
  voxel.weight = std::uint8_t(std::min(weight + 1, max_weight));
}

/// Updates the block's kBlockVoxels voxels (index (z * 8 + y) * 8 + x) from the frame, scalar. `twin` (may be
/// null): the same block of a second volume on the same grid, updated from the same measurements (projection and
/// lookups shared), as if it were integrated on its own.
inline void integrateBlockScalar(Voxel* voxels, const BlockInCamera& b, const FrameView& f, Voxel* twin = nullptr) {
  int i = 0;
  for (int z = 0; z < kBlockSide; ++z)
    for (int y = 0; y < kBlockSide; ++y) {
      float row[3];
      for (int c = 0; c < 3; ++c) row[c] = (b.origin[c] + b.step_z[c] * float(z)) + b.step_y[c] * float(y);
      for (int x = 0; x < kBlockSide; ++x, ++i) {
        const float X = row[0] + b.step_x[0] * float(x), Y = row[1] + b.step_x[1] * float(x);
        const float Z = row[2] + b.step_x[2] * float(x);
        const float inv_z = 1.0f / (Z > 0.0f ? Z : 1.0f);
        const float fu = f.fx * X * inv_z + f.cx + 0.5f, fv = f.fy * Y * inv_z + f.cy + 0.5f;
        if (!(Z > 0.0f && fu >= 0.0f && fv >= 0.0f && fu < float(f.w) && fv < float(f.h))) continue;
        const int pixel = int(fv) * f.w + int(fu);  // truncation of a non-negative value: round to nearest
        const float d = f.depth[pixel];
        if (!(d >= f.min_depth && d <= f.max_depth)) continue;
        const float eta = d - Z;
        if (eta < -f.mu) continue;  // far behind the surface: occluded, no information
        const float sdf = std::min(1.0f, eta * f.inv_mu);
        const Rgb8* seen = f.colour ? f.colour + pixel : nullptr;
        updateVoxel(voxels[i], sdf, seen, f.max_weight);
        if (twin) updateVoxel(twin[i], sdf, seen, f.max_weight);
      }
    }
}

/// The same, vectorised over voxels (dispatched; the scalar one under RGBDSLAM_SIMD=scalar). Bit-identical.
void integrateBlock(Voxel* voxels, const BlockInCamera& b, const FrameView& f, Voxel* twin = nullptr);

/// One pixel row of block allocation (InfiniTAM step 2): the rays of every `stride`-th pixel, each sampled at
/// `band_samples` points from -mu to +mu along the ray around its measurement.
struct AllocationRow {
  const float* depth = nullptr;  ///< the row's depths (metres), w of them
  int w = 0, v = 0, stride = 1, band_samples = 1;
  float fx = 0, fy = 0, cx = 0, cy = 0;
  float min_depth = 0, max_depth = 0;
  float R[3][3] = {}, t[3] = {};  ///< T_volume_cam
  float mu = 0, band_step = 0, inv_block = 0;  ///< truncation, spacing of the samples, 1 / block edge (m)
  int rays() const { return w > 0 ? (w + stride - 1) / stride : 0; }
};

/// The block coordinates of a row's samples: ray j (pixel u = j * stride) is valid[j] when its depth is in
/// range, and its sample k lies in block (x, y, z)[k * padded + j].
struct AllocationSamples {
  int rays = 0, padded = 0;
  std::vector<std::uint8_t> valid;
  std::vector<std::int32_t> x, y, z;
  /// Per ray, bit k (k < 32; later samples always count as new): sample k may lie in a block the row has not
  /// listed yet, i.e. the ray is valid and the previous ray is not, or its sample k lies in another block.
  /// Neighbouring rays mostly cross the same blocks (a block spans ~10 rays), so most bits are clear.
  std::vector<std::uint32_t> fresh;
  void resize(int n_rays, int n_padded, int band_samples) {
    rays = n_rays, padded = n_padded;
    valid.resize(std::size_t(padded));
    fresh.resize(std::size_t(padded));
    for (auto* c : {&x, &y, &z}) c->resize(std::size_t(padded) * std::size_t(band_samples));
  }
};

inline constexpr std::uint32_t kAlwaysFresh = ~std::uint32_t(0);

/// `fresh` of rays [first, last) (last < 0: all) from their samples, scalar: the reference of the vector kernel's.
inline void freshSamplesScalar(int band_samples, AllocationSamples& s, int first = 0, int last = -1) {
  for (int j = first; j < (last < 0 ? s.rays : last); ++j) {
    if (!s.valid[j]) {
      s.fresh[j] = 0;
      continue;
    }
    if (j == 0 || !s.valid[j - 1]) {
      s.fresh[j] = kAlwaysFresh;
      continue;
    }
    std::uint32_t bits = band_samples > 32 ? kAlwaysFresh : 0;
    for (int k = 0; k < std::min(band_samples, 32); ++k) {
      const std::size_t at = std::size_t(k) * s.padded + j;
      if (s.x[at] != s.x[at - 1] || s.y[at] != s.y[at - 1] || s.z[at] != s.z[at - 1]) bits |= std::uint32_t(1) << k;
    }
    s.fresh[j] = bits;
  }
}

/// Ray j of the row, scalar: the reference of the vector kernel, same operations in the same order.
inline void allocationRayScalar(const AllocationRow& a, int j, AllocationSamples& out) {
  const int u = j * a.stride;
  const float d = a.depth[u];
  out.valid[j] = d >= a.min_depth && d <= a.max_depth;
  if (!out.valid[j]) return;
  const float p_cam[3] = {(float(u) - a.cx) / a.fx * d, (float(a.v) - a.cy) / a.fy * d, d};
  const float norm = std::sqrt(p_cam[0] * p_cam[0] + (p_cam[1] * p_cam[1] + p_cam[2] * p_cam[2]));
  const float unit[3] = {p_cam[0] / norm, p_cam[1] / norm, p_cam[2] / norm};
  float dir[3], p[3];
  for (int c = 0; c < 3; ++c) {
    dir[c] = a.R[c][0] * unit[0] + (a.R[c][1] * unit[1] + a.R[c][2] * unit[2]);
    p[c] = (a.R[c][0] * p_cam[0] + (a.R[c][1] * p_cam[1] + a.R[c][2] * p_cam[2])) + a.t[c];
  }
  std::int32_t* block[3] = {out.x.data(), out.y.data(), out.z.data()};
  for (int k = 0; k < a.band_samples; ++k) {
    const float s = -a.mu + a.band_step * float(k);
    for (int c = 0; c < 3; ++c)
      block[c][std::size_t(k) * out.padded + j] = std::int32_t(std::floor((p[c] + dir[c] * s) * a.inv_block));
  }
}

/// Every ray of the row and `fresh` (dispatched; scalar under RGBDSLAM_SIMD=scalar). Bit-identical to
/// allocationRayScalar and freshSamplesScalar.
void allocationSamples(const AllocationRow& a, AllocationSamples& out);

std::string target();

}  // namespace rgbdslam::integrate_kernels
