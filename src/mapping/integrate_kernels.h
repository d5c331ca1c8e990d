#pragma once
// The per-voxel body of TSDF integration (KinectFusion Eq. 9-13; InfiniTAM's Shared/ITMSceneReconstruction
// pattern) on plain data: the frame as pointers and sizes, one block's voxels and where they lie in the camera.
// tsdf_volume.cpp's CPU loop calls it per block; integrate_simd.cpp has the Highway version, tested against
// the scalar one here bit for bit.
#include <algorithm>
#include <cstdint>
#include <string>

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

std::string target();

}  // namespace rgbdslam::integrate_kernels
