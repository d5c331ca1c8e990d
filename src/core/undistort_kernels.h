#pragma once
// The resampling of undistortDepth / undistortColour / undistortInto (camera.cpp) as a row kernel on plain data:
// the scalar reference here, the Highway version in undistort_simd.cpp (bit-identical, tested against this).
// Each pixel's nearest raw pixel and bilinear cell come from its raw-image coordinates (UndistortMap).
#include <cstdint>
#include <string>

#include "rgbdslam/core/fast_floor.h"
#include "rgbdslam/core/image.h"

namespace rgbdslam::undistort_kernels {

/// One row of ideal pixels: their raw coordinates, the raw images' size, and the images to resample (a null
/// source skips that image).
struct Row {
  const float* map_u;
  const float* map_v;
  int n;              ///< pixels in the row
  int width, height;  ///< of the raw images
  const float* depth;  ///< raw depth (width x height) or null
  float* depth_out;    ///< n pixels
  const Rgb8* colour;  ///< raw colour (width x height) or null
  Rgb8* colour_out;    ///< n pixels
};

/// The bilinear mix of one channel, in the order the vector path computes it (no fused multiply-add).
inline std::uint8_t bilinearMix(float ax, float ay, float p00, float p10, float p01, float p11) {
  const float top = (1 - ax) * p00 + ax * p10;
  const float bottom = (1 - ax) * p01 + ax * p11;
  return static_cast<std::uint8_t>((1 - ay) * top + ay * bottom + 0.5f);  // >= 0: as std::lround
}

/// Pixels [begin, n) of the row. Depth: the nearest raw pixel (round half away from zero, as std::lround), 0
/// outside. Colour: the float bilinear mix of the raw cell's four pixels, black where the cell is not inside
/// (features on the colour image are sensitive to single levels: an 8-bit fixed-point mix moved a RANSAC pose
/// on a real fr1 pair).
inline void resampleRowScalar(const Row& r, int begin = 0) {
  const int W = r.width, H = r.height;
  for (int u = begin; u < r.n; ++u) {
    const float x = r.map_u[u], y = r.map_v[u];
    if (r.depth) {
      const int su = x >= 0.0f ? static_cast<int>(x + 0.5f) : -static_cast<int>(0.5f - x);
      const int sv = y >= 0.0f ? static_cast<int>(y + 0.5f) : -static_cast<int>(0.5f - y);
      r.depth_out[u] = su >= 0 && sv >= 0 && su < W && sv < H ? r.depth[sv * W + su] : 0.0f;
    }
    if (r.colour) {
      const int x0 = fastFloor(x), y0 = fastFloor(y);  // exact within the map's +/-1e6
      if (x0 < 0 || y0 < 0 || x0 + 1 >= W || y0 + 1 >= H) {
        r.colour_out[u] = Rgb8{};
        continue;
      }
      const float ax = x - static_cast<float>(x0), ay = y - static_cast<float>(y0);
      const Rgb8* c = r.colour + (y0 * W + x0);
      const Rgb8 &c00 = c[0], &c10 = c[1], &c01 = c[W], &c11 = c[W + 1];
      r.colour_out[u] = Rgb8{bilinearMix(ax, ay, c00.r, c10.r, c01.r, c11.r), bilinearMix(ax, ay, c00.g, c10.g, c01.g, c11.g),
                             bilinearMix(ax, ay, c00.b, c10.b, c01.b, c11.b)};
    }
  }
}

/// The same, vectorised over u (dispatched; the scalar one under RGBDSLAM_SIMD=scalar). Bit-identical.
void resampleRow(const Row& r);

std::string target();

}  // namespace rgbdslam::undistort_kernels
