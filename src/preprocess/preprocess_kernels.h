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

/// Rows [v_begin, v_end) into out (the whole image, w floats per row), vectorised over u, each pair's range weight
/// computed once for both its pixels (dispatched; rows of bilateral3RowScalar under RGBDSLAM_SIMD=scalar).
/// Bit-identical.
void bilateral3Rows(const float* raw, int w, int h, int v_begin, int v_end, const Bilateral3& k, float* out);

std::string target();

/// Row v (1 <= v < h - 1) of the normal map of a vertex map (xyz per pixel, row-major), pixels 1..w-2: the
/// cross product of the central differences, facing the camera; zero where a neighbour is invalid or its depth
/// differs from the centre's by more than max_relative_jump x depth (KinectFusion Sect. 3.2). Scalar.
/// The normal at centre vertex c from its left, right, top and bottom neighbours (zero where one is missing or
/// lies across a depth jump): the plain loop's body, which the vector row kernel matches bit for bit.
inline void normalAt(const float* c, const float* l, const float* r, const float* t, const float* b,
                     float max_relative_jump, float* n_out) {
  n_out[0] = n_out[1] = n_out[2] = 0.0f;
  if (!(c[2] > 0.0f) || !(l[2] > 0.0f) || !(r[2] > 0.0f) || !(t[2] > 0.0f) || !(b[2] > 0.0f)) return;
  const float jump = max_relative_jump * c[2];
  if (std::abs(l[2] - c[2]) > jump || std::abs(r[2] - c[2]) > jump || std::abs(t[2] - c[2]) > jump ||
      std::abs(b[2] - c[2]) > jump)
    return;
  const float ax = r[0] - l[0], ay = r[1] - l[1], az = r[2] - l[2];
  const float bx = b[0] - t[0], by = b[1] - t[1], bz = b[2] - t[2];
  float nx = ay * bz - az * by, ny = az * bx - ax * bz, nz = ax * by - ay * bx;
  const float norm = std::sqrt(nx * nx + (ny * ny + nz * nz));  // Eigen's norm() and dot() sum as a0 + (a1 + a2)
  if (!(norm > 0.0f)) return;
  nx /= norm, ny /= norm, nz /= norm;
  if (nx * c[0] + (ny * c[1] + nz * c[2]) > 0.0f) nx = -nx, ny = -ny, nz = -nz;  // face the camera
  n_out[0] = nx, n_out[1] = ny, n_out[2] = nz;
}

inline void normalRowScalar(const float* vertices, int w, int v, float max_relative_jump, float* out) {
  const float* row = vertices + std::size_t(v) * w * 3;
  const float* up = row - std::size_t(w) * 3;
  const float* down = row + std::size_t(w) * 3;
  for (int u = 1; u < w - 1; ++u) {
    const float* c = row + 3 * u;
    normalAt(c, c - 3, c + 3, up + 3 * u, down + 3 * u, max_relative_jump, out + std::size_t(u) * 3);
  }
}

/// The same, vectorised over u (dispatched). Bit-identical.
void normalRow(const float* vertices, int w, int v, float max_relative_jump, float* out);

/// Pixel (u, v) of a depth image (row pitch w) in the camera frame: ((u - cx) fx_inv z, (v - cy) fy_inv z, z), zero
/// without a valid depth.
struct BackProjection {
  float fx_inv, fy_inv, cx, cy;
  void at(const float* depth, int w, int u, int v, float out[3]) const {
    const float z = depth[std::size_t(v) * w + u];
    if (!(z > 0.0f)) {  // validDepth
      out[0] = out[1] = out[2] = 0.0f;
      return;
    }
    out[0] = (float(u) - cx) * fx_inv * z, out[1] = (float(v) - cy) * fy_inv * z, out[2] = z;
  }
};
/// Row v of the strided vertex and normal maps (frame_pyramid.cpp): at every stride-th pixel u of the row, the
/// back-projected vertex and normalAt() of its four neighbours' vertices (zero on the image border); packed xyz rows
/// `vertices` and `normals` (w pixels each, only the strided ones written). Scalar.
inline void stridedVertexNormalRowScalar(const float* depth, int w, int h, int v, int stride, const BackProjection& p,
                                         float max_relative_jump, float* vertices, float* normals, int u_begin = 0) {
  for (int u = u_begin; u < w; u += stride) {
    float c[3], l[3], r[3], t[3], b[3];
    p.at(depth, w, u, v, c);
    float* vo = vertices + 3 * std::size_t(u);
    float* no = normals + 3 * std::size_t(u);
    vo[0] = c[0], vo[1] = c[1], vo[2] = c[2];
    if (u < 1 || v < 1 || u > w - 2 || v > h - 2 || !(c[2] > 0.0f)) {  // the normal row kernel's interior
      no[0] = no[1] = no[2] = 0.0f;
      continue;
    }
    p.at(depth, w, u - 1, v, l), p.at(depth, w, u + 1, v, r), p.at(depth, w, u, v - 1, t), p.at(depth, w, u, v + 1, b);
    normalAt(c, l, r, t, b, max_relative_jump, no);
  }
}

/// The same, vectorised over the row's strided pixels (dispatched). Bit-identical.
void stridedVertexNormalRow(const float* depth, int w, int h, int v, int stride, const BackProjection& p,
                            float max_relative_jump, float* vertices, float* normals);

/// One output row of downsampleDepth: pixel u averages the valid ones of its 2x2 block (top row r0, bottom r1,
/// in the order top-left, top-right, bottom-left, bottom-right) within max_relative_jump x the first valid one's
/// depth; 0 where none is valid. Scalar.
inline void downsampleRowScalar(const float* r0, const float* r1, int w_out, float max_relative_jump, float* out,
                                int begin = 0) {
  for (int u = begin; u < w_out; ++u) {
    const float taps[4] = {r0[2 * u], r0[2 * u + 1], r1[2 * u], r1[2 * u + 1]};
    float ref = 0.0f, sum = 0.0f;
    int count = 0;
    for (const float d : taps) {
      if (!(d > 0.0f)) continue;  // validDepth
      if (count == 0) ref = d;
      if (std::abs(d - ref) > max_relative_jump * ref) continue;
      sum += d;
      ++count;
    }
    out[u] = count > 0 ? sum / float(count) : 0.0f;
  }
}

/// The same, vectorised over u (dispatched). Bit-identical.
void downsampleRow(const float* r0, const float* r1, int w_out, float max_relative_jump, float* out);

/// Luma of n packed RGB pixels (greyValue's formula and order), scalar.
inline void greyRowScalar(const std::uint8_t* rgb, int n, float* out, int begin = 0) {
  for (int u = begin; u < n; ++u) {
    const std::uint8_t* c = rgb + 3 * std::size_t(u);
    out[u] = (0.299f * float(c[0]) + 0.587f * float(c[1]) + 0.114f * float(c[2])) * (1.0f / 255.0f);
  }
}

/// The same, vectorised over u (dispatched). Bit-identical.
void greyRow(const std::uint8_t* rgb, int n, float* out);

}  // namespace rgbdslam::preprocess_kernels

namespace rgbdslam {
/// The plain per-pixel bilateral loop (any radius): the scalar twin the vector kernel is tested against.
/// bilateralFilterDepth() runs the vector kernel for radius 1 (bit-identical).
DepthImage bilateralFilterDepthReference(const DepthImage& depth, const BilateralOptions& options);

}  // namespace rgbdslam
