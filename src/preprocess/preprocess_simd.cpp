// Highway versions of preprocess_kernels.h. Compiled with -ffp-contract=off (src/preprocess/CMakeLists.txt) and
// the scalar operation order, so the results are bit-identical to the scalar kernels.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "preprocess/preprocess_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include <algorithm>
#include <utility>
#include <vector>

#include "core/gather-inl.h"

#include "preprocess/preprocess_kernels.h"
#include "rgbdslam/core/simd.h"

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::preprocess_kernels {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;
using simd_gather::HWY_NAMESPACE::Gather;

const char* TargetName() { return hwy::TargetName(HWY_TARGET); }

/// Rows [v_begin, v_end) of the filtered image (out: the whole image, w per row). A tap's range weight depends on
/// its pair of pixels only (|d - d0| is the same either way round; a pair with an invalid depth gets no weight,
/// and a pixel whose own depth is invalid is 0 whatever its sums), so each of the four pairs a pixel opens
/// (right, down-left, down, down-right) is weighed once, into a row buffer, and its other end reads the weight
/// back: 4 gathers per pixel instead of 8 (a band's first row weighs its pairs with the row above too). The taps
/// are summed in bilateral3Pixel's order (dy, then dx) with the same values, so the output is the same to the bit.
void Bilateral3Rows(const float* HWY_RESTRICT raw, int w, int h, int v_begin, int v_end, const Bilateral3& k,
                    float* HWY_RESTRICT out) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  const int N = int(hn::Lanes(d));
  const int interior_begin = std::max(v_begin, 1), interior_end = std::min(v_end, h - 1);
  if (w < N + 2 || interior_begin >= interior_end) {
    for (int v = v_begin; v < v_end; ++v) bilateral3RowScalar(raw, w, h, v, k, out + std::size_t(v) * w);
    return;
  }
  for (int v = v_begin; v < interior_begin; ++v) bilateral3RowScalar(raw, w, h, v, k, out + std::size_t(v) * w);
  const auto lo = hn::Set(d, k.min_depth), hi = hn::Set(d, k.max_depth), zero = hn::Zero(d);
  const auto limit = hn::Set(d, k.range_limit), bpm = hn::Set(d, k.bins_per_metre), half = hn::Set(d, 0.5f);
  auto clip = [&](hn::Vec<decltype(d)> x) { return hn::IfThenElseZero(hn::And(hn::Ge(x, lo), hn::Le(x, hi)), x); };
  // The range weight of the pairs (p[x], q[x]) of N pixels, stored at pairs[x].
  const auto weigh = [&](const float* p, const float* q, float* pairs) {
    const auto dp = clip(hn::LoadU(d, p)), dq = clip(hn::LoadU(d, q));
    const auto diff = hn::Abs(hn::Sub(dq, dp));
    const auto use = hn::And(hn::And(hn::Gt(dp, zero), hn::Gt(dq, zero)), hn::Lt(diff, limit));
    const auto bin = hn::ConvertTo(di, hn::IfThenElseZero(use, hn::Add(hn::Mul(diff, bpm), half)));
    hn::StoreU(hn::IfThenElseZero(use, Gather(d, k.range_weight, bin)), d, pairs);
  };
  // Over x in [begin, end) (at least N long), the last vector overlapping: the same values again.
  const auto sweep = [&](int begin, int end, auto&& body) {
    int x = begin;
    for (; x + N <= end; x += N) body(x);
    if (x < end) body(end - N);
  };
  // Per row: right pairs (x, x+1); with the row below: down (x), down-right (x, x+1), down-left (x, x-1) pairs,
  // for the row above (`up`, from the previous row's `down`) and this row (`down`).
  static thread_local std::vector<float> buffer;
  buffer.resize(std::size_t(7) * w);
  float* right = buffer.data();
  float* up[3] = {right + w, right + 2 * w, right + 3 * w};    // down, down-right, down-left pairs of row v - 1
  float* down[3] = {right + 4 * w, right + 5 * w, right + 6 * w};  // the same of row v
  const auto weighDown = [&](int v, float* pairs[3]) {
    const float* row = raw + std::size_t(v) * w;
    const float* below = row + w;
    sweep(0, w, [&](int x) { weigh(row + x, below + x, pairs[0] + x); });
    sweep(0, w - 1, [&](int x) { weigh(row + x, below + x + 1, pairs[1] + x); });
    sweep(1, w, [&](int x) { weigh(row + x, below + x - 1, pairs[2] + x); });
  };
  weighDown(interior_begin - 1, up);
  const auto centre_weight = hn::Set(d, k.spatial[4] * k.range_weight[0]);
  for (int v = interior_begin; v < interior_end; ++v) {
    const float* rows[3] = {raw + std::size_t(v - 1) * w, raw + std::size_t(v) * w, raw + std::size_t(v + 1) * w};
    float* out_row = out + std::size_t(v) * w;
    sweep(0, w - 1, [&](int x) { weigh(rows[1] + x, rows[1] + x + 1, right + x); });
    weighDown(v, down);
    out_row[0] = bilateral3Pixel(raw, w, h, 0, v, k);
    // Each tap's pair weight, in bilateral3Pixel's order (dy, then dx): up-left is the down-right pair of (u-1, v-1),
    // up-right the down-left pair of (u+1, v-1), left the right pair of u-1.
    const float* pair_of[9] = {up[1] - 1, up[0], up[2] + 1, right - 1, nullptr, right, down[2], down[0], down[1]};
    sweep(1, w - 1, [&](int u) {
      const auto d0 = clip(hn::LoadU(d, rows[1] + u));
      auto sum = zero, weight = zero;
      for (int dy = 0; dy < 3; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int tap = dy * 3 + dx + 1;
          const auto dd = clip(hn::LoadU(d, rows[dy] + u + dx));
          // The centre's pair is itself: weighed where its depth is valid (its difference is 0, its bin 0).
          const auto wgt = tap == 4 ? hn::IfThenElseZero(hn::Gt(d0, zero), centre_weight)
                                    : hn::Mul(hn::Set(d, k.spatial[tap]), hn::LoadU(d, pair_of[tap] + u));
          sum = hn::Add(sum, hn::Mul(wgt, dd));
          weight = hn::Add(weight, wgt);
        }
      hn::StoreU(hn::IfThenElseZero(hn::Gt(d0, zero), hn::Div(sum, weight)), d, out_row + u);
    });
    out_row[w - 1] = bilateral3Pixel(raw, w, h, w - 1, v, k);
    std::swap(up, down);
  }
  for (int v = std::max(interior_end, v_begin); v < v_end; ++v)
    bilateral3RowScalar(raw, w, h, v, k, out + std::size_t(v) * w);
}

/// normalAt() for the lanes, in its order of operations: the centre c's normal from its left, right, top and
/// bottom neighbours' vertices (xyz each), facing the camera; zero where `ok` is false, a depth is invalid or
/// further than max_relative_jump x the centre's from it, or the cross product vanishes.
template <class D, class M>
HWY_INLINE void NormalAtLanes(D d, const hn::Vec<D> c[3], const hn::Vec<D> l[3], const hn::Vec<D> r[3],
                              const hn::Vec<D> t[3], const hn::Vec<D> b[3], hn::Vec<D> max_relative_jump, M ok,
                              hn::Vec<D> n[3]) {
  using V = hn::Vec<D>;
  const auto zero = hn::Zero(d);
  ok = hn::And(ok, hn::And(hn::And(hn::Gt(c[2], zero), hn::Gt(l[2], zero)),
                           hn::And(hn::And(hn::Gt(r[2], zero), hn::Gt(t[2], zero)), hn::Gt(b[2], zero))));
  const V jump = hn::Mul(max_relative_jump, c[2]);
  const auto near = [&](V z) { return hn::Not(hn::Gt(hn::Abs(hn::Sub(z, c[2])), jump)); };
  ok = hn::And(ok, hn::And(hn::And(near(l[2]), near(r[2])), hn::And(near(t[2]), near(b[2]))));
  const V ax = hn::Sub(r[0], l[0]), ay = hn::Sub(r[1], l[1]), az = hn::Sub(r[2], l[2]);
  const V bx = hn::Sub(b[0], t[0]), by = hn::Sub(b[1], t[1]), bz = hn::Sub(b[2], t[2]);
  V nx = hn::Sub(hn::Mul(ay, bz), hn::Mul(az, by)), ny = hn::Sub(hn::Mul(az, bx), hn::Mul(ax, bz));
  V nz = hn::Sub(hn::Mul(ax, by), hn::Mul(ay, bx));
  const V norm = hn::Sqrt(hn::Add(hn::Mul(nx, nx), hn::Add(hn::Mul(ny, ny), hn::Mul(nz, nz))));
  ok = hn::And(ok, hn::Gt(norm, zero));
  const V safe = hn::IfThenElse(ok, norm, hn::Set(d, 1.0f));
  nx = hn::Div(nx, safe), ny = hn::Div(ny, safe), nz = hn::Div(nz, safe);
  const auto away = hn::Gt(hn::Add(hn::Mul(nx, c[0]), hn::Add(hn::Mul(ny, c[1]), hn::Mul(nz, c[2]))), zero);
  n[0] = hn::IfThenElseZero(ok, hn::IfThenElse(away, hn::Neg(nx), nx));
  n[1] = hn::IfThenElseZero(ok, hn::IfThenElse(away, hn::Neg(ny), ny));
  n[2] = hn::IfThenElseZero(ok, hn::IfThenElse(away, hn::Neg(nz), nz));
}

void NormalRow(const float* HWY_RESTRICT vertices, int w, int v, float max_relative_jump, float* HWY_RESTRICT out) {
  const hn::ScalableTag<float> d;
  const int N = int(hn::Lanes(d));
  if (w - 2 < N) return normalRowScalar(vertices, w, v, max_relative_jump, out);
  const float* row = vertices + std::size_t(v) * w * 3;
  const float* up = row - std::size_t(w) * 3;
  const float* down = row + std::size_t(w) * 3;
  const auto rel = hn::Set(d, max_relative_jump);
  const auto all = hn::Eq(hn::Zero(d), hn::Zero(d));
  auto body = [&](int u) {
    hn::Vec<decltype(d)> c[3], l[3], r[3], t[3], b[3], n[3];
    hn::LoadInterleaved3(d, row + 3 * u, c[0], c[1], c[2]);
    hn::LoadInterleaved3(d, row + 3 * (u - 1), l[0], l[1], l[2]);
    hn::LoadInterleaved3(d, row + 3 * (u + 1), r[0], r[1], r[2]);
    hn::LoadInterleaved3(d, up + 3 * u, t[0], t[1], t[2]);
    hn::LoadInterleaved3(d, down + 3 * u, b[0], b[1], b[2]);
    NormalAtLanes(d, c, l, r, t, b, rel, all, n);
    hn::StoreInterleaved3(n[0], n[1], n[2], d, out + 3 * u);
  };
  int u = 1;
  for (; u + N <= w - 1; u += N) body(u);
  if (u < w - 1) body(w - 1 - N);  // overlapping last vector: same values again
}

// Lanes are the row's strided pixels: the five depths gathered (neighbours outside the image read the centre and
// are masked), the vertices and normalAt() in its order, stored through a buffer at the strided positions.
void StridedVertexNormalRow(const float* HWY_RESTRICT depth, int w, int h, int v, int stride, const BackProjection& p,
                            float max_relative_jump, float* HWY_RESTRICT vertices, float* HWY_RESTRICT normals) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  using V = hn::Vec<decltype(d)>;
  const int N = int(hn::Lanes(d));
  const int lanes_total = (w + stride - 1) / stride;
  if (N < 4 || v < 1 || v > h - 2) return stridedVertexNormalRowScalar(depth, w, h, v, stride, p, max_relative_jump, vertices, normals);
  const auto zero = hn::Zero(d), jump_rel = hn::Set(d, max_relative_jump);
  const auto fx_inv = hn::Set(d, p.fx_inv), fy_inv = hn::Set(d, p.fy_inv), cx = hn::Set(d, p.cx), cy = hn::Set(d, p.cy);
  const float* row = depth + std::size_t(v) * w;
  const auto lane = hn::Iota(di, 0);
  const auto vy = hn::Set(d, float(v)), vy_up = hn::Set(d, float(v - 1)), vy_down = hn::Set(d, float(v + 1));
  HWY_ALIGN float out[6][HWY_MAX_BYTES / sizeof(float)];
  int k0 = 0;
  // Whole vectors whose pixels all lie in the row (lanes_total * stride <= w + stride - 1).
  for (; k0 + N <= lanes_total; k0 += N) {
    const auto u = hn::Mul(hn::Add(lane, hn::Set(di, k0)), hn::Set(di, stride));
    const auto interior = hn::RebindMask(d, hn::And(hn::Gt(u, hn::Zero(di)), hn::Lt(u, hn::Set(di, w - 1))));
    const auto left = hn::IfThenElse(hn::RebindMask(di, interior), hn::Sub(u, hn::Set(di, 1)), u);
    const auto right = hn::IfThenElse(hn::RebindMask(di, interior), hn::Add(u, hn::Set(di, 1)), u);
    const V uf = hn::ConvertTo(d, u);
    const auto vertex = [&](V z, V x_pixel, V y_pixel, V xyz[3]) {  // BackProjection::at
      const auto valid = hn::Gt(z, zero);
      xyz[0] = hn::IfThenElseZero(valid, hn::Mul(hn::Mul(hn::Sub(x_pixel, cx), fx_inv), z));
      xyz[1] = hn::IfThenElseZero(valid, hn::Mul(hn::Mul(hn::Sub(y_pixel, cy), fy_inv), z));
      xyz[2] = hn::IfThenElseZero(valid, z);
    };
    V c[3], l[3], r[3], t[3], b[3];
    vertex(Gather(d, row, u), uf, vy, c);
    vertex(Gather(d, row, left), hn::ConvertTo(d, left), vy, l);
    vertex(Gather(d, row, right), hn::ConvertTo(d, right), vy, r);
    vertex(Gather(d, row - w, u), uf, vy_up, t);
    vertex(Gather(d, row + w, u), uf, vy_down, b);
    V n[3];
    NormalAtLanes(d, c, l, r, t, b, jump_rel, interior, n);
    hn::Store(c[0], d, out[0]), hn::Store(c[1], d, out[1]), hn::Store(c[2], d, out[2]);
    hn::Store(n[0], d, out[3]), hn::Store(n[1], d, out[4]), hn::Store(n[2], d, out[5]);
    for (int k = 0; k < N; ++k) {
      const std::size_t at = 3 * std::size_t(k0 + k) * stride;
      for (int a = 0; a < 3; ++a) vertices[at + a] = out[a][k], normals[at + a] = out[3 + a][k];
    }
  }
  stridedVertexNormalRowScalar(depth, w, h, v, stride, p, max_relative_jump, vertices, normals, k0 * stride);
}

// Lanes are output pixels; each tap's use is a mask and unused taps add 0 (exact), so the sums are the scalar's.
void DownsampleRow(const float* HWY_RESTRICT r0, const float* HWY_RESTRICT r1, int w_out, float max_relative_jump,
                   float* HWY_RESTRICT out) {
  const hn::ScalableTag<float> d;
  const int N = int(hn::Lanes(d));
  const auto zero = hn::Zero(d), one = hn::Set(d, 1.0f), jump = hn::Set(d, max_relative_jump);
  int u = 0;
  for (; u + N <= w_out; u += N) {
    hn::Vec<decltype(d)> t[4];
    hn::LoadInterleaved2(d, r0 + 2 * u, t[0], t[1]);
    hn::LoadInterleaved2(d, r1 + 2 * u, t[2], t[3]);
    auto ref = zero, sum = zero, count = zero;
    auto have_ref = hn::Lt(one, zero);  // all false
    for (const auto& tap : t) {
      const auto valid = hn::Gt(tap, zero);
      ref = hn::IfThenElse(hn::AndNot(have_ref, valid), tap, ref);
      have_ref = hn::Or(have_ref, valid);
      const auto use = hn::And(valid, hn::Not(hn::Gt(hn::Abs(hn::Sub(tap, ref)), hn::Mul(jump, ref))));
      sum = hn::Add(sum, hn::IfThenElseZero(use, tap));
      count = hn::Add(count, hn::IfThenElseZero(use, one));
    }
    hn::StoreU(hn::IfThenElseZero(hn::Gt(count, zero), hn::Div(sum, hn::IfThenElse(hn::Gt(count, zero), count, one))),
               d, out + u);
  }
  downsampleRowScalar(r0, r1, w_out, max_relative_jump, out, u);
}

// Lanes are pixels: their bytes de-interleaved, widened to floats, weighted in greyValue's order.
void GreyRow(const std::uint8_t* HWY_RESTRICT rgb, int n, float* HWY_RESTRICT out) {
  const hn::ScalableTag<float> d;
  const hn::Rebind<std::uint8_t, decltype(d)> d8;
  const hn::RebindToSigned<decltype(d)> di;
  const int N = int(hn::Lanes(d));
  const auto wr = hn::Set(d, 0.299f), wg = hn::Set(d, 0.587f), wb = hn::Set(d, 0.114f), scale = hn::Set(d, 1.0f / 255.0f);
  int u = 0;
  for (; u + N <= n; u += N) {
    hn::Vec<decltype(d8)> r, g, b;
    hn::LoadInterleaved3(d8, rgb + 3 * std::size_t(u), r, g, b);
    const auto f = [&](hn::Vec<decltype(d8)> c) { return hn::ConvertTo(d, hn::PromoteTo(di, c)); };
    hn::StoreU(hn::Mul(hn::Add(hn::Add(hn::Mul(wr, f(r)), hn::Mul(wg, f(g))), hn::Mul(wb, f(b))), scale), d, out + u);
  }
  greyRowScalar(rgb, n, out, u);
}

}  // namespace HWY_NAMESPACE
}  // namespace rgbdslam::preprocess_kernels
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace rgbdslam::preprocess_kernels {
HWY_EXPORT(TargetName);
HWY_EXPORT(Bilateral3Rows);
HWY_EXPORT(NormalRow);
HWY_EXPORT(DownsampleRow);
HWY_EXPORT(StridedVertexNormalRow);
HWY_EXPORT(GreyRow);

void normalRow(const float* vertices, int w, int v, float max_relative_jump, float* out) {
  if (simd::scalar()) return normalRowScalar(vertices, w, v, max_relative_jump, out);
  HWY_DYNAMIC_DISPATCH(NormalRow)(vertices, w, v, max_relative_jump, out);
}

void stridedVertexNormalRow(const float* depth, int w, int h, int v, int stride, const BackProjection& p,
                            float max_relative_jump, float* vertices, float* normals) {
  if (simd::scalar()) return stridedVertexNormalRowScalar(depth, w, h, v, stride, p, max_relative_jump, vertices, normals);
  HWY_DYNAMIC_DISPATCH(StridedVertexNormalRow)(depth, w, h, v, stride, p, max_relative_jump, vertices, normals);
}

void downsampleRow(const float* r0, const float* r1, int w_out, float max_relative_jump, float* out) {
  if (simd::scalar()) return downsampleRowScalar(r0, r1, w_out, max_relative_jump, out);
  HWY_DYNAMIC_DISPATCH(DownsampleRow)(r0, r1, w_out, max_relative_jump, out);
}

void greyRow(const std::uint8_t* rgb, int n, float* out) {
  if (simd::scalar()) return greyRowScalar(rgb, n, out);
  HWY_DYNAMIC_DISPATCH(GreyRow)(rgb, n, out);
}

void bilateral3Rows(const float* raw, int w, int h, int v_begin, int v_end, const Bilateral3& k, float* out) {
  if (simd::scalar()) {
    for (int v = v_begin; v < v_end; ++v) bilateral3RowScalar(raw, w, h, v, k, out + std::size_t(v) * w);
    return;
  }
  HWY_DYNAMIC_DISPATCH(Bilateral3Rows)(raw, w, h, v_begin, v_end, k, out);
}

std::string target() { return simd::scalar() ? "scalar" : HWY_DYNAMIC_DISPATCH(TargetName)(); }

namespace {
const simd::KernelRegistration kBilateral("preprocess.bilateral_depth", &target);
const simd::KernelRegistration kNormals("preprocess.normals", &target);  // same dispatch as the filter
}  // namespace
}  // namespace rgbdslam::preprocess_kernels
#endif  // HWY_ONCE
