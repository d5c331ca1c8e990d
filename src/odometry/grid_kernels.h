#pragma once
// Per-row and per-hypothesis kernels of the hypothesis grid (seed 001) on plain data (pointers, sizes,
// intrinsics), so that a GPU backend can reuse the bodies. The vector versions (grid_simd.cpp, Highway with
// run-time dispatch) are tested against the scalar ones here.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>

namespace rgbdslam::grid_kernels {

constexpr float kMinDepth = 0.05f;  // points nearer than this to the reference camera cannot be projected

/// Pixel i takes neighbour n's feature when that is nearer than its own (distance d_n + 1).
inline void relax(std::int32_t* d, std::int32_t* f, std::size_t i, std::size_t n) {
  const std::int32_t candidate = d[n] + 1;
  if (candidate < d[i]) d[i] = candidate, f[i] = f[n];
}

/// The vertical half of one chamfer step (Rosenfeld & Pfaltz, unit 8-neighbour weights): every pixel u of the
/// row (d, f: distance, nearest feature) against pixels u-1, u, u+1 of the finished row (od, of) above it
/// (forward scan) or below it (backward scan). Rows are independent in u, so this vectorises.
inline void relaxFromRowScalar(std::int32_t* d, std::int32_t* f, const std::int32_t* od, const std::int32_t* of,
                               int W) {
  for (int u = 0; u < W; ++u) {
    std::int32_t best = od[u], nearest = of[u];
    if (u > 0 && od[u - 1] < best) best = od[u - 1], nearest = of[u - 1];
    if (u + 1 < W && od[u + 1] < best) best = od[u + 1], nearest = of[u + 1];
    if (best + 1 < d[u]) d[u] = best + 1, f[u] = nearest;
  }
}

/// The horizontal half: left to right (forward) or right to left (backward) along one row. A serial chain.
inline void relaxAlongRowForward(std::int32_t* d, std::int32_t* f, int W) {
  std::int32_t prev = d[0], prev_f = f[0];
  for (int u = 1; u < W; ++u) {
    const std::int32_t c = prev + 1;
    const bool take = c < d[u];
    prev = take ? c : d[u];
    prev_f = take ? prev_f : f[u];
    d[u] = prev, f[u] = prev_f;
  }
}
inline void relaxAlongRowBackward(std::int32_t* d, std::int32_t* f, int W) {
  std::int32_t prev = d[W - 1], prev_f = f[W - 1];
  for (int u = W - 2; u >= 0; --u) {
    const std::int32_t c = prev + 1;
    const bool take = c < d[u];
    prev = take ? c : d[u];
    prev_f = take ? prev_f : f[u];
    d[u] = prev, f[u] = prev_f;
  }
}

/// The vector version of relaxFromRowScalar (dispatched; the scalar one under RGBDSLAM_SIMD=scalar).
void relaxFromRow(std::int32_t* d, std::int32_t* f, const std::int32_t* od, const std::int32_t* of, int W);

/// The constants of one scoring pass (reference camera, N1 table, cap).
struct Projection {
  float fx, fy, cx, cy, max_u, max_v;
  int width;
  const float* nearest;  // 4 floats per pixel: x, y, z, 0 (16-byte aligned)
  float cap;
};

/// The current frame's samples (structure of arrays, each contour padded to a multiple of 8 with zero weights).
struct Samples {
  const float* weight;
  const int* contour_begin;  // contours + 1 entries
  const float* contour_length_padded;  // padded with ones to a multiple of 8
  int contours;
  double total_length;
};

/// exp(x) for x <= 0, vectorisable (2^k * polynomial(2^f)); relative error below 2e-7 on [-80, 0].
inline float fastExpNonPositive(float x) {
  x = std::max(x, -80.0f) * 1.44269504088896341f;  // to base 2
  const float k = std::floor(x);
  const float f = x - k;  // [0, 1)
  const float p = 1.0f + f * (0.693147182f + f * (0.240226507f + f * (0.0555041087f + f * (0.00961812911f +
                                                                     f * (0.00133335581f + f * 0.000154034659f)))));
  std::int32_t bits;
  std::memcpy(&bits, &p, 4);
  bits += std::int32_t(k) << 23;
  float r;
  std::memcpy(&r, &bits, 4);
  return r;
}

/// L(theta) of Eq. (1) for the rotated samples z* shifted by o: per-sample pseudo-distance (Eq. 2's
/// integrand), weighted per contour, Eq. (3) per contour. `s` is scratch (one float per padded contour).
/// Vector version, dispatched.
double likelihood(const Samples& cur, const float* zx, const float* zy, const float* zz, float ox, float oy,
                  float oz, const Projection& p, float alpha, float* s);

/// Instruction set the grid kernels dispatch to ("scalar" under RGBDSLAM_SIMD=scalar).
std::string target();

}  // namespace rgbdslam::grid_kernels
