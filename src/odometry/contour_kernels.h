#pragma once
// The per-pixel body of the depth contours' first step (seed 001 Sect. 3.2: thresholded depth gradient, near side
// of the step) on plain data, so that a GPU backend can reuse it. contours_simd.cpp (Highway, run-time dispatch)
// runs it N pixels at a time where a pixel's 3x3 window is all valid, and this body elsewhere; the two are tested
// bit for bit against each other (tests/test_simd.cpp). Compiled without FMA contraction on both sides.
#include <array>
#include <cmath>
#include <cstdint>

#include "rgbdslam/core/image.h"

namespace rgbdslam::contour_kernels {

/// One depth image (metres, row-major, <= 0 or NaN invalid) and where a row's result goes.
struct GradientImage {
  const float* depth = nullptr;
  int width = 0, height = 0;
  float relative_threshold = 0.0f;  ///< an edge needs |Sobel gradient| > this x its depth
};

/// An invalid neighbour takes the first valid depth found by marching on in its direction across the hole (up to
/// kHoleMarch pixels), else the centre's depth: an object bordering a sensor shadow then still shows its step to
/// the background behind the shadow, while a hole alone makes no edge.
constexpr int kHoleMarch = 12;

/// Sobel gradient (gx, gy) in metres per pixel and the 3x3 window's mean at pixel (u, v). False for an invalid
/// centre or a border pixel.
inline bool sobelAt(const GradientImage& g, int u, int v, float& gx, float& gy, float& window_mean) {
  const int W = g.width, H = g.height;
  if (u < 1 || v < 1 || u >= W - 1 || v >= H - 1) return false;
  const float centre = g.depth[std::size_t(v) * W + u];
  if (!validDepth(centre)) return false;
  std::array<float, 9> w;
  float sum = 0.0f;
  for (int dv = -1, k = 0; dv <= 1; ++dv)
    for (int du = -1; du <= 1; ++du, ++k) {
      float d = g.depth[std::size_t(v + dv) * W + (u + du)];
      for (int step = 2; !validDepth(d) && step <= kHoleMarch; ++step) {
        const int mu = u + step * du, mv = v + step * dv;
        if (mu < 0 || mv < 0 || mu >= W || mv >= H) break;
        d = g.depth[std::size_t(mv) * W + mu];
      }
      w[k] = validDepth(d) ? d : centre;
      sum += w[k];
    }
  window_mean = sum / 9.0f;
  gx = ((w[2] + 2 * w[5] + w[8]) - (w[0] + 2 * w[3] + w[6])) / 8.0f;
  gy = ((w[6] + 2 * w[7] + w[8]) - (w[0] + 2 * w[1] + w[2])) / 8.0f;
  return true;
}

/// Pixel (u, v): candidate 1 and its unit edge tangent (-gy, gx) / |g| when the gradient passes the threshold on
/// the near side of the step (depth below the window mean); else candidate 0 and tangent (0, 0).
inline void edgePixel(const GradientImage& g, int u, int v, std::uint8_t* candidate, float* tangent) {
  float gx, gy, mean;
  candidate[u] = 0;
  tangent[2 * u] = tangent[2 * u + 1] = 0.0f;
  if (!sobelAt(g, u, v, gx, gy, mean)) return;
  const float norm = std::sqrt(gx * gx + gy * gy);
  const float d = g.depth[std::size_t(v) * g.width + u];
  if (norm > g.relative_threshold * d && d < mean) {
    candidate[u] = 1;
    tangent[2 * u] = -gy / norm;
    tangent[2 * u + 1] = gx / norm;
  }
}

/// Row v: candidate[0..W) and tangent[0..2W) (x, y per pixel).
inline void edgeRowScalar(const GradientImage& g, int v, std::uint8_t* candidate, float* tangent) {
  for (int u = 0; u < g.width; ++u) edgePixel(g, u, v, candidate, tangent);
}

/// The vector version of edgeRowScalar (dispatched; the scalar one under RGBDSLAM_SIMD=scalar).
void edgeRow(const GradientImage& g, int v, std::uint8_t* candidate, float* tangent);

}  // namespace rgbdslam::contour_kernels
