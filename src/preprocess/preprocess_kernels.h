#pragma once
// Per-pixel kernels of the depth preprocessing on plain data (pointers, sizes, constants), called by the thin
// CPU loops of frame_pyramid.cpp; preprocess_simd.cpp has the Highway versions (tested against these).
#include <cmath>
#include <cstdint>
#include <string>

#include "rgbdslam/preprocess/frame_pyramid.h"

namespace rgbdslam::preprocess_kernels {

/// The 3x3 bilateral filter (KinectFusion Sect. 3.2) with the depth clipping folded in: a raw depth outside
/// [min_depth, max_depth] (or not finite) counts as invalid, as if clipped to 0 first.
struct Bilateral3 {
  float spatial[9];            ///< exp(-(dx^2 + dy^2) / (2 sigma_s^2)), row-major over dy, dx in -1..1
  const float* range_weight;   ///< exp(-diff^2 / (2 sigma_d^2)) at diff = bin / bins_per_metre
  int range_bins;
  float range_limit;           ///< taps with |d - d0| >= this get no weight
  float bins_per_metre;
  float min_depth, max_depth;
};

inline float clipDepth(float d, float min_depth, float max_depth) {
  return (d >= min_depth && d <= max_depth) ? d : 0.0f;  // NaN and inf fail both tests
}

/// One output pixel, scalar (any position, the image border included).
inline float bilateral3Pixel(const float* raw, int w, int h, int u, int v, const Bilateral3& k) {
  const float d0 = clipDepth(raw[std::size_t(v) * w + u], k.min_depth, k.max_depth);
  if (!(d0 > 0.0f)) return 0.0f;
  float sum = 0.0f, weight = 0.0f;
  for (int dy = (v > 0 ? -1 : 0); dy <= (v + 1 < h ? 1 : 0); ++dy) {
    const float* row = raw + std::size_t(v + dy) * w;
    for (int dx = (u > 0 ? -1 : 0); dx <= (u + 1 < w ? 1 : 0); ++dx) {
      const float d = clipDepth(row[u + dx], k.min_depth, k.max_depth);
      if (!(d > 0.0f)) continue;
      const float diff = std::abs(d - d0);
      if (diff >= k.range_limit) continue;
      const float wgt = k.spatial[(dy + 1) * 3 + dx + 1] * k.range_weight[int(diff * k.bins_per_metre + 0.5f)];
      sum += wgt * d;
      weight += wgt;
    }
  }
  return sum / weight;  // weight >= 1 from the centre pixel itself
}

/// Row v of the filtered image into out (w pixels), scalar.
inline void bilateral3RowScalar(const float* raw, int w, int h, int v, const Bilateral3& k, float* out) {
  for (int u = 0; u < w; ++u) out[u] = bilateral3Pixel(raw, w, h, u, v, k);
}

/// The same, vectorised over u (dispatched; the scalar one under RGBDSLAM_SIMD=scalar). Bit-identical.
void bilateral3Row(const float* raw, int w, int h, int v, const Bilateral3& k, float* out);

std::string target();

}  // namespace rgbdslam::preprocess_kernels

namespace rgbdslam {
/// The plain per-pixel bilateral loop (any radius): the scalar twin the vector kernel is tested against.
/// bilateralFilterDepth() runs the vector kernel for radius 1 (bit-identical).
DepthImage bilateralFilterDepthReference(const DepthImage& depth, const BilateralOptions& options);

}  // namespace rgbdslam
