#pragma once
// Per-row and per-hypothesis kernels of the hypothesis grid (seed 001) on plain data (pointers, sizes,
// intrinsics), so that a GPU backend can reuse the bodies. The vector versions (grid_simd.cpp, Highway with
// run-time dispatch) are tested against the scalar ones here.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>

#include "rgbdslam/odometry/distance_map.h"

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

/// The distance map by the tiled wavefront of seed 001 Fig. 2 (pixel-by-pixel raster scans on skewed tiles,
/// TBB over each anti-diagonal; `parallel` false: one plain raster scan). computeDistanceMap() now runs the
/// row steps above by default (vectorised; on 2 cores faster than the wavefront) and the plain raster scans with
/// `parallel` false; this is kept as a twin for the tests.
DistanceMap computeDistanceMapTiled(const Image<std::uint8_t>& features, const DistanceMapOptions& options);

/// N1 as a table (Sect. 3.3, "texture memory"): for pixels [u0, u1) of row v, the camera-frame point
/// (x, y, z, 0) of each pixel's nearest feature pixel (all zero without one). nearest: the distance map's
/// v * W + u of that feature; depth: the image the features came from. Scalar reference.
struct NearestPointTable {
  const std::int32_t* nearest;
  const float* depth;
  int width;
  float fx, fy, cx, cy;
};
inline void nearestPointsRowScalar(const NearestPointTable& t, int v, float* out) {
  const int W = t.width;
  const float inv_w = 1.0f / float(W);
  const std::int32_t* nearest = t.nearest + std::size_t(v) * W;
  for (int u = 0; u < W; ++u) {
    float* o = out + 4 * std::size_t(u);
    const std::int32_t n = nearest[u];
    if (n < 0) {
      o[0] = o[1] = o[2] = o[3] = 0.0f;
      continue;
    }
    int nv = int(float(n) * inv_w);  // n / W without an integer division per pixel, corrected to be exact
    if (nv * W > n) --nv;
    if ((nv + 1) * W <= n) ++nv;
    const int nu = n - nv * W;
    const float z = t.depth[n];
    o[0] = (float(nu) - t.cx) / t.fx * z, o[1] = (float(nv) - t.cy) / t.fy * z, o[2] = z, o[3] = 0.0f;
  }
}
/// The same, vectorised (dispatched). Bit-identical (no FMA contraction in grid_simd.cpp).
void nearestPointsRow(const NearestPointTable& t, int v, float* out);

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

/// One contour's term of Eq. (3) over its length, exp(-alpha s / len), by 2^k * polynomial(2^f) as
/// fastExpNonPositive but with the multiply-adds fused when `fma` (as a vector target with native FMA does), times
/// len: the kernel and its scalar twin share it, so both give the same bits.
inline float contourTerm(float s, float len, float alpha, bool fma) {
  constexpr float log2e = 1.44269504088896341f;
  const float x = std::max(((-alpha) * (s / len)) * log2e, -80.0f * log2e);
  const float k = std::floor(x), f = x - k;
  float poly = 0.000154034659f;
  for (const float coef : {0.00133335581f, 0.00961812911f, 0.0555041087f, 0.240226507f, 0.693147182f, 1.0f})
    poly = fma ? std::fma(poly, f, coef) : poly * f + coef;
  std::int32_t bits;
  std::memcpy(&bits, &poly, 4);
  bits += std::int32_t(std::lrint(k)) << 23;
  float e;
  std::memcpy(&e, &bits, 4);
  return len * e;
}

/// An upper bound of contourTerm(s, len, alpha, ...) without exp(): exp(y) >= 1 + y + y^2 / 2 + y^3 / 6 for
/// y = alpha s / len >= 0 (the two agree to third order near 0, where likelihoodBelow's margin covers rounding).
inline float contourTermBound(float s, float len, float alpha) {
  const float y = alpha * (s / len);
  return len / (1.0f + y * (1.0f + y * (0.5f + y * (1.0f / 6.0f))));
}

/// Whether a likelihood whose contour terms so far sum to at most `so_far`, with contours of `remaining` length
/// still to score, is certainly below `at_least`: each term of Eq. (3) is at most its contour's length (exp of a
/// non-positive number; the polynomial's error is 2e-7 and the float sums' well below the 1e-4 margin).
inline bool likelihoodBelow(double so_far, double remaining, double total_length, double at_least) {
  return (so_far + std::max(remaining, 0.0)) * (1.0 + 1e-4) < at_least * total_length;
}

/// likelihood()'s pruning test, contour by contour (the kernel and its scalar twin both run it): a contour just
/// scored counts with contourTermBound until its group's exact terms are in, the contours still to score with
/// their lengths.
class PruningBound {
 public:
  PruningBound(double at_least, double total_length)
      : at_least_(at_least), total_length_(total_length), remaining_(total_length) {}
  bool active() const { return at_least_ > 0.0; }
  /// After contour s / len: whether the likelihood is now certainly below at_least (`last`: no contour follows).
  bool below(float s, float len, float alpha, bool last) {
    remaining_ -= len;
    group_ += contourTermBound(s, len, alpha);
    return !last && likelihoodBelow(exact_ + group_, remaining_, total_length_, at_least_);
  }
  /// The exact terms of every contour so far, summed over the lanes, replace their bounds.
  void groupDone(double exact) { exact_ = exact, group_ = 0.0; }

 private:
  double at_least_, total_length_, remaining_, exact_ = 0.0, group_ = 0.0;
};

/// L(theta) of Eq. (1) for the rotated samples z* shifted by o: per-sample pseudo-distance (Eq. 2's
/// integrand), weighted per contour, Eq. (3) per contour. `s` is scratch (one float per padded contour).
/// With at_least > 0 the scoring stops, returning -1, once the likelihood is certainly below it (the grid
/// search passes its best so far); a likelihood it returns is the same bits either way. Vector version,
/// dispatched.
double likelihood(const Samples& cur, const float* zx, const float* zy, const float* zz, float ox, float oy,
                  float oz, const Projection& p, float alpha, float* s, double at_least = 0.0);

/// What decides likelihood()'s exact result on a target: its lanes (8, or 4 on SSE4 / SSSE3) and whether its
/// multiply-adds are fused.
struct KernelShape {
  int lanes = 8;
  bool fma = true;
};
/// The shape of the target likelihood() dispatches to now.
KernelShape likelihoodShape();

/// likelihood()'s scalar twin, lane by lane: the same operations in the same order for a target of the given
/// shape, so the result is bit-identical to the vector kernel's (tested on every path).
double likelihoodScalar(const Samples& cur, const float* zx, const float* zy, const float* zz, float ox, float oy,
                        float oz, const Projection& p, float alpha, float* s, KernelShape shape,
                        double at_least = 0.0);

/// Instruction set the grid kernels dispatch to ("scalar" under RGBDSLAM_SIMD=scalar).
std::string target();

}  // namespace rgbdslam::grid_kernels
