// Highway version of contour_kernels.h: the depth contours' Sobel step, N pixels at a time. Where a pixel's whole
// 3x3 window is valid (nearly every pixel off the sensor's holes) the arithmetic is the scalar body's, operation
// for operation (no FMA: -ffp-contract=off), so the bits are the same; pixels next to a hole take the scalar
// body, whose march across the hole has no vector form worth having.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "odometry/contours_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include "odometry/contour_kernels.h"
#include "rgbdslam/core/simd.h"

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::contour_kernels {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

const char* TargetName() { return hwy::TargetName(HWY_TARGET); }

void EdgeRow(const GradientImage& g, int v, std::uint8_t* HWY_RESTRICT candidate, float* HWY_RESTRICT tangent) {
  const hn::ScalableTag<float> df;
  const hn::Rebind<std::int32_t, decltype(df)> di;
  const hn::Rebind<std::uint8_t, decltype(df)> d8;
  const int N = int(hn::Lanes(df)), W = g.width;
  if (v < 1 || v >= g.height - 1 || W < N + 2) return edgeRowScalar(g, v, candidate, tangent);
  const float* up = g.depth + std::size_t(v - 1) * W;
  const float* mid = up + W;
  const float* down = mid + W;
  const auto zero = hn::Zero(df), two = hn::Set(df, 2.0f), eighth = hn::Set(df, 0.125f), nine = hn::Set(df, 9.0f);
  const auto threshold = hn::Set(df, g.relative_threshold);
  edgePixel(g, 0, v, candidate, tangent);
  int u = 1;
  for (; u + N <= W - 1; u += N) {
    // The window in the scalar body's order k = 0..8: (u-1, v-1), (u, v-1), (u+1, v-1), (u-1, v), ...
    const auto w0 = hn::LoadU(df, up + u - 1), w1 = hn::LoadU(df, up + u), w2 = hn::LoadU(df, up + u + 1);
    const auto w3 = hn::LoadU(df, mid + u - 1), w4 = hn::LoadU(df, mid + u), w5 = hn::LoadU(df, mid + u + 1);
    const auto w6 = hn::LoadU(df, down + u - 1), w7 = hn::LoadU(df, down + u), w8 = hn::LoadU(df, down + u + 1);
    const auto centre_valid = hn::Gt(w4, zero);
    auto all_valid = hn::And(hn::And(hn::And(hn::Gt(w0, zero), hn::Gt(w1, zero)), hn::And(hn::Gt(w2, zero), hn::Gt(w3, zero))),
                             hn::And(hn::And(hn::Gt(w5, zero), hn::Gt(w6, zero)), hn::And(hn::Gt(w7, zero), hn::Gt(w8, zero))));
    all_valid = hn::And(all_valid, centre_valid);
    // sum = ((0 + w0) + w1) + ... + w8; 0 + w0 is w0.
    auto sum = hn::Add(w0, w1);
    sum = hn::Add(sum, w2), sum = hn::Add(sum, w3), sum = hn::Add(sum, w4), sum = hn::Add(sum, w5);
    sum = hn::Add(sum, w6), sum = hn::Add(sum, w7), sum = hn::Add(sum, w8);
    const auto mean = hn::Div(sum, nine);
    // x / 8 and x * 0.125 are the same correctly rounded value.
    const auto gx = hn::Mul(hn::Sub(hn::Add(hn::Add(w2, hn::Mul(two, w5)), w8), hn::Add(hn::Add(w0, hn::Mul(two, w3)), w6)), eighth);
    const auto gy = hn::Mul(hn::Sub(hn::Add(hn::Add(w6, hn::Mul(two, w7)), w8), hn::Add(hn::Add(w0, hn::Mul(two, w1)), w2)), eighth);
    const auto norm = hn::Sqrt(hn::Add(hn::Mul(gx, gx), hn::Mul(gy, gy)));
    const auto edge = hn::And(all_valid, hn::And(hn::Gt(norm, hn::Mul(threshold, w4)), hn::Lt(w4, mean)));
    const auto tx = hn::IfThenElseZero(edge, hn::Div(hn::Neg(gy), norm));
    const auto ty = hn::IfThenElseZero(edge, hn::Div(gx, norm));
    hn::StoreInterleaved2(tx, ty, df, tangent + 2 * u);
    const auto flag = hn::IfThenElseZero(hn::RebindMask(di, edge), hn::Set(di, 1));
    hn::StoreU(hn::DemoteTo(d8, flag), d8, candidate + u);
    // Valid centres beside a hole: the scalar body (it marches across the hole).
    const auto beside_hole = hn::AndNot(all_valid, centre_valid);
    if (!hn::AllFalse(df, beside_hole)) {
      HWY_ALIGN std::uint8_t bits[8] = {};
      hn::StoreMaskBits(df, beside_hole, bits);
      for (int j = 0; j < N; ++j)
        if ((bits[j >> 3] >> (j & 7)) & 1) edgePixel(g, u + j, v, candidate, tangent);
    }
  }
  for (; u < W; ++u) edgePixel(g, u, v, candidate, tangent);
}

}  // namespace HWY_NAMESPACE
}  // namespace rgbdslam::contour_kernels
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace rgbdslam::contour_kernels {
HWY_EXPORT(TargetName);
HWY_EXPORT(EdgeRow);

void edgeRow(const GradientImage& g, int v, std::uint8_t* candidate, float* tangent) {
  if (simd::scalar()) return edgeRowScalar(g, v, candidate, tangent);
  HWY_DYNAMIC_DISPATCH(EdgeRow)(g, v, candidate, tangent);
}

namespace {
std::string target() { return simd::scalar() ? "scalar" : HWY_DYNAMIC_DISPATCH(TargetName)(); }
const simd::KernelRegistration kContours("grid.contour_gradient", &target);
}  // namespace
}  // namespace rgbdslam::contour_kernels
#endif  // HWY_ONCE
