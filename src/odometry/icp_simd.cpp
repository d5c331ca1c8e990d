// Highway version of icp_kernels.h: lanes are a row's source pixels (every stride-th), the target's maps are
// gathered, and the 28 sums are kept per lane and reduced once per row.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "odometry/icp_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include "core/gather-inl.h"

#include "odometry/icp_kernels.h"
#include "rgbdslam/core/simd.h"

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::icp_kernels {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;
using simd_gather::HWY_NAMESPACE::Gather;

const char* TargetName() { return hwy::TargetName(HWY_TARGET); }

/// Adds one vector of weighted rows to the upper triangle of J^T W J (acc[0..20]) and J^T W r (acc[21..26]).
template <class V>
HWY_INLINE void addRows(V* HWY_RESTRICT acc, const V J[6], V r, V w) {
  int k = 0;
  for (int i = 0; i < 6; ++i) {
    const V wJi = hn::Mul(w, J[i]);
    for (int j = i; j < 6; ++j, ++k) acc[k] = hn::MulAdd(wJi, J[j], acc[k]);
    acc[21 + i] = hn::MulAdd(wJi, r, acc[21 + i]);
  }
}

/// The xyz of pixel `pixel` of a packed xyz map (vertices or normals): x and y as one 64-bit element per pixel
/// (core/gather-inl.h), z on its own: two thirds of the elements of three 32-bit gathers.
template <class D>
HWY_INLINE void GatherXyz(D d, const float* HWY_RESTRICT map, hn::Vec<hn::RebindToSigned<D>> pixel, hn::Vec<D>& x,
                          hn::Vec<D>& y, hn::Vec<D>& z) {
  const auto index = hn::Mul(pixel, hn::Set(hn::RebindToSigned<D>(), 3));
  z = Gather(d, map + 2, index);
  simd_gather::HWY_NAMESPACE::GatherAdjacent(d, map, index, x, y);
}

void AccumulateRow(const LevelView& src, const LevelView& dst, const PairGates& g, int v, int stride, RowSums& sums,
                   Pair* HWY_RESTRICT pairs, int* n_pairs) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  using V = hn::Vec<decltype(d)>;
  const int N = int(hn::Lanes(d));
  const int lanes_total = (src.w + stride - 1) / stride;
  if (N < 4 || !depthPowerHasVectorPath(g.depth_power))
    return accumulateRowScalar(src, dst, g, v, stride, sums, pairs, n_pairs);
  const auto zero = hn::Zero(d), one = hn::Set(d, 1.0f), half = hn::Set(d, 0.5f), threshold = hn::Set(d, 0.5f);
  const auto fx = hn::Set(d, dst.fx), fy = hn::Set(d, dst.fy), cx = hn::Set(d, dst.cx), cy = hn::Set(d, dst.cy);
  const auto wf = hn::Set(d, float(dst.w)), hf = hn::Set(d, float(dst.h));
  const auto max_d2 = hn::Set(d, g.max_d2), min_cos = hn::Set(d, g.min_cos), huber = hn::Set(d, g.huber);
  V R[9], t[3];
  for (int i = 0; i < 9; ++i) R[i] = hn::Set(d, g.R[i]);
  for (int i = 0; i < 3; ++i) t[i] = hn::Set(d, g.t[i]);
  V acc[29];  // J^T W J (21), J^T W r (6), r^T W r, r^T r
  for (V& a : acc) a = zero;
  int valid = 0, count = 0, n = 0;
  const float* vrow = src.vertices + std::size_t(v) * src.w * 3;
  const float* nrow = src.normals + std::size_t(v) * src.w * 3;
  const auto lane = hn::Iota(di, 0);
  const auto dst_w = hn::Set(di, dst.w);
  HWY_ALIGN float qbuf[3][HWY_MAX_BYTES / sizeof(float)];
  // The source's planes (LevelView::packed) when they are for this stride and hold whole vectors.
  const int pitch = src.packed_pitch;
  const float* planes = src.packed && src.packed_stride == stride && v % stride == 0 && pitch % N == 0 &&
                                pitch >= lanes_total
                            ? src.packed + std::size_t(v / stride) * 6 * std::size_t(pitch)
                            : nullptr;
  for (int k0 = 0; k0 < lanes_total; k0 += N) {
    const auto in_row = hn::RebindMask(d, hn::Lt(hn::Add(lane, hn::Set(di, k0)), hn::Set(di, lanes_total)));
    // Source pixel u = (k0 + lane) * stride: its floats start at 3 u (lanes past the row read pixel 0).
    V px, py, pz, nx, ny, nz;
    if (planes) {  // zero past the row, like the pixel-0 values gathered below they fail in_row
      px = hn::LoadU(d, planes + k0), py = hn::LoadU(d, planes + pitch + k0), pz = hn::LoadU(d, planes + 2 * pitch + k0);
      nx = hn::LoadU(d, planes + 3 * pitch + k0), ny = hn::LoadU(d, planes + 4 * pitch + k0);
      nz = hn::LoadU(d, planes + 5 * pitch + k0);
    } else {
      const auto idx = hn::IfThenElseZero(hn::RebindMask(di, in_row), hn::Mul(hn::Add(lane, hn::Set(di, k0)), hn::Set(di, 3 * stride)));
      px = Gather(d, vrow, idx), py = Gather(d, vrow + 1, idx), pz = Gather(d, vrow + 2, idx);
      nx = Gather(d, nrow, idx), ny = Gather(d, nrow + 1, idx), nz = Gather(d, nrow + 2, idx);
    }
    auto ok = hn::And(in_row, hn::And(hn::Gt(pz, zero), hn::Gt(hn::MulAdd(nx, nx, hn::MulAdd(ny, ny, hn::Mul(nz, nz))), threshold)));
    valid += int(hn::CountTrue(d, ok));
    if (hn::AllFalse(d, ok)) continue;
    const V qx = hn::Add(hn::MulAdd(R[0], px, hn::MulAdd(R[1], py, hn::Mul(R[2], pz))), t[0]);
    const V qy = hn::Add(hn::MulAdd(R[3], px, hn::MulAdd(R[4], py, hn::Mul(R[5], pz))), t[1]);
    const V qz = hn::Add(hn::MulAdd(R[6], px, hn::MulAdd(R[7], py, hn::Mul(R[8], pz))), t[2]);
    ok = hn::And(ok, hn::Gt(qz, zero));
    const V inv_z = hn::Div(one, hn::IfThenElse(ok, qz, one));
    const V fu = hn::Add(hn::MulAdd(hn::Mul(fx, qx), inv_z, cx), half);
    const V fv = hn::Add(hn::MulAdd(hn::Mul(fy, qy), inv_z, cy), half);
    ok = hn::And(ok, hn::And(hn::And(hn::Ge(fu, zero), hn::Ge(fv, zero)), hn::And(hn::Lt(fu, wf), hn::Lt(fv, hf))));
    if (hn::AllFalse(d, ok)) continue;
    const auto ok_i = hn::RebindMask(di, ok);
    const auto tpix = hn::IfThenElseZero(ok_i, hn::Add(hn::Mul(hn::ConvertTo(di, hn::IfThenElseZero(ok, fv)), dst_w),
                                                       hn::ConvertTo(di, hn::IfThenElseZero(ok, fu))));
    V mx, my, mz, mnx, mny, mnz;
    GatherXyz(d, dst.vertices, tpix, mx, my, mz);
    GatherXyz(d, dst.normals, tpix, mnx, mny, mnz);
    ok = hn::And(ok, hn::And(hn::Gt(mz, zero), hn::Gt(hn::MulAdd(mnx, mnx, hn::MulAdd(mny, mny, hn::Mul(mnz, mnz))), threshold)));
    const V dx = hn::Sub(qx, mx), dy = hn::Sub(qy, my), dz = hn::Sub(qz, mz);
    ok = hn::And(ok, hn::Not(hn::Gt(hn::MulAdd(dx, dx, hn::MulAdd(dy, dy, hn::Mul(dz, dz))), max_d2)));
    const V rnx = hn::MulAdd(R[0], nx, hn::MulAdd(R[1], ny, hn::Mul(R[2], nz)));
    const V rny = hn::MulAdd(R[3], nx, hn::MulAdd(R[4], ny, hn::Mul(R[5], nz)));
    const V rnz = hn::MulAdd(R[6], nx, hn::MulAdd(R[7], ny, hn::Mul(R[8], nz)));
    ok = hn::And(ok, hn::Not(hn::Lt(hn::MulAdd(rnx, mnx, hn::MulAdd(rny, mny, hn::Mul(rnz, mnz))), min_cos)));
    if (hn::AllFalse(d, ok)) continue;
    const V r = hn::MulAdd(mnx, dx, hn::MulAdd(mny, dy, hn::Mul(mnz, dz)));
    const V J[6] = {mnx, mny, mnz, hn::NegMulAdd(qz, mny, hn::Mul(qy, mnz)), hn::NegMulAdd(qx, mnz, hn::Mul(qz, mnx)),
                    hn::NegMulAdd(qy, mnx, hn::Mul(qx, mny))};
    const V abs_r = hn::Abs(r);
    V w = g.huber > 0.0f ? hn::IfThenElse(hn::Gt(abs_r, huber), hn::Div(huber, hn::IfThenElse(hn::Gt(abs_r, huber), abs_r, one)), one) : one;
    if (g.depth_power != 0.0f) {  // 2 or 3 here
      const V z = hn::IfThenElse(ok, mz, one);
      V zp = hn::Mul(z, z);
      if (g.depth_power == 3.0f) zp = hn::Mul(zp, z);
      w = hn::Div(w, zp);
    }
    w = hn::IfThenElseZero(ok, w);
    addRows(acc, J, r, w);
    acc[27] = hn::MulAdd(hn::Mul(w, r), r, acc[27]);
    const V r_ok = hn::IfThenElseZero(ok, r);
    acc[28] = hn::MulAdd(r_ok, r_ok, acc[28]);
    count += int(hn::CountTrue(d, ok));
    if (pairs) {
      hn::Store(qx, d, qbuf[0]);
      hn::Store(qy, d, qbuf[1]);
      hn::Store(qz, d, qbuf[2]);
      alignas(8) std::uint8_t bits[8] = {};
      hn::StoreMaskBits(d, ok, bits);
      for (int l = 0; l < N; ++l)
        if (bits[l / 8] >> (l % 8) & 1) pairs[n++] = Pair{(k0 + l) * stride, {qbuf[0][l], qbuf[1][l], qbuf[2][l]}};
    }
  }
  for (int i = 0; i < 21; ++i) sums.JtJ[i] += hn::GetLane(hn::SumOfLanes(d, acc[i]));
  for (int i = 0; i < 6; ++i) sums.Jtr[i] += hn::GetLane(hn::SumOfLanes(d, acc[21 + i]));
  sums.r2 += hn::GetLane(hn::SumOfLanes(d, acc[27]));
  sums.e2 += hn::GetLane(hn::SumOfLanes(d, acc[28]));
  sums.count += count;
  sums.valid += valid;
  if (n_pairs) *n_pairs = n;
}

void PhotometricRow(const IntensityView& t, const float* HWY_RESTRICT src_row, const Pair* HWY_RESTRICT pairs, int n,
                    float lambda, float huber_c, RowSums& sums) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  using V = hn::Vec<decltype(d)>;
  const int N = int(hn::Lanes(d));
  if (N < 4) return photometricRowScalar(t, src_row, pairs, n, lambda, huber_c, sums);
  static_assert(sizeof(Pair) == 4 * sizeof(float), "a pair is u then q: four 32-bit words");
  const float* pf = reinterpret_cast<const float*>(pairs);
  const std::int32_t* pu = reinterpret_cast<const std::int32_t*>(pairs);
  const auto zero = hn::Zero(d), one = hn::Set(d, 1.0f);
  const auto fx = hn::Set(d, t.fx), fy = hn::Set(d, t.fy), cx = hn::Set(d, t.cx), cy = hn::Set(d, t.cy);
  const auto u_max = hn::Set(d, float(t.w - 1)), v_max = hn::Set(d, float(t.h - 1));
  const auto lam = hn::Set(d, lambda), hub = hn::Set(d, huber_c);
  const auto lane = hn::Iota(di, 0);
  const auto w_i = hn::Set(di, t.w);
  V acc[27];  // J^T W J (21), J^T W r (6)
  for (V& a : acc) a = zero;
  for (int k0 = 0; k0 < n; k0 += N) {
    const auto in_i = hn::Lt(hn::Add(lane, hn::Set(di, k0)), hn::Set(di, n));
    const auto pidx = hn::IfThenElseZero(in_i, hn::ShiftLeft<2>(hn::Add(lane, hn::Set(di, k0))));
    // The pairs are (u, q) structs: whole vectors of them de-interleaved from a contiguous load, the tail gathered.
    V qx, qy, qz;
    hn::Vec<decltype(di)> u_src;
    if (k0 + N <= n) {
      V u_bits;
      hn::LoadInterleaved4(d, pf + 4 * std::size_t(k0), u_bits, qx, qy, qz);
      u_src = hn::BitCast(di, u_bits);
    } else {
      qx = Gather(d, pf + 1, pidx), qy = Gather(d, pf + 2, pidx), qz = Gather(d, pf + 3, pidx);
      u_src = Gather(di, pu, pidx);
    }
    auto ok = hn::And(hn::RebindMask(d, in_i), hn::Gt(qz, zero));
    const V inv_z = hn::Div(one, hn::IfThenElse(ok, qz, one));
    const V u = hn::Add(hn::Mul(hn::Mul(fx, qx), inv_z), cx), v = hn::Add(hn::Mul(hn::Mul(fy, qy), inv_z), cy);
    ok = hn::And(ok, hn::And(hn::And(hn::Ge(u, zero), hn::Ge(v, zero)), hn::And(hn::Lt(u, u_max), hn::Lt(v, v_max))));
    if (hn::AllFalse(d, ok)) continue;
    const auto ok_i = hn::RebindMask(di, ok);
    const auto u0 = hn::ConvertTo(di, hn::IfThenElseZero(ok, u)), v0 = hn::ConvertTo(di, hn::IfThenElseZero(ok, v));
    const V a = hn::Sub(u, hn::ConvertTo(d, u0)), b = hn::Sub(v, hn::ConvertTo(d, v0));
    const auto i00 = hn::IfThenElseZero(ok_i, hn::Add(hn::Mul(v0, w_i), u0));
    const auto i01 = hn::Add(i00, w_i);  // the cell's lower row; each row's right pixel is its left + 1
    // Each row of the cell is a left-right pair: one 64-bit element per lane (core/gather-inl.h).
    using simd_gather::HWY_NAMESPACE::GatherAdjacent;
    V d00, d10, d01, d11;
    GatherAdjacent(d, t.depth, i00, d00, d10);
    GatherAdjacent(d, t.depth, i01, d01, d11);
    ok = hn::And(ok, hn::And(hn::And(hn::Gt(d00, zero), hn::Gt(d10, zero)), hn::And(hn::Gt(d01, zero), hn::Gt(d11, zero))));
    if (hn::AllFalse(d, ok)) continue;
    V I00, I10, I01, I11;
    GatherAdjacent(d, t.intensity, i00, I00, I10);
    GatherAdjacent(d, t.intensity, i01, I01, I11);
    const V src = Gather(d, src_row, hn::IfThenElseZero(hn::RebindMask(di, ok), u_src));
    const V na = hn::Sub(one, a), nb = hn::Sub(one, b);
    const V top = hn::Add(hn::Mul(na, I00), hn::Mul(a, I10)), bottom = hn::Add(hn::Mul(na, I01), hn::Mul(a, I11));
    const V r = hn::Sub(hn::Add(hn::Mul(nb, top), hn::Mul(b, bottom)), src);
    const V dI_du = hn::Add(hn::Mul(nb, hn::Sub(I10, I00)), hn::Mul(b, hn::Sub(I11, I01)));
    const V dI_dv = hn::Add(hn::Mul(na, hn::Sub(I01, I00)), hn::Mul(a, hn::Sub(I11, I10)));
    const V gx = hn::Mul(hn::Mul(dI_du, fx), inv_z), gy = hn::Mul(hn::Mul(dI_dv, fy), inv_z);
    const V gz = hn::Neg(hn::Mul(hn::Mul(hn::Add(hn::Mul(hn::Mul(dI_du, fx), qx), hn::Mul(hn::Mul(dI_dv, fy), qy)), inv_z), inv_z));
    const V J[6] = {gx, gy, gz, hn::Sub(hn::Mul(qy, gz), hn::Mul(qz, gy)), hn::Sub(hn::Mul(qz, gx), hn::Mul(qx, gz)),
                    hn::Sub(hn::Mul(qx, gy), hn::Mul(qy, gx))};
    const V abs_r = hn::Abs(r);
    V w = lam;
    if (huber_c > 0.0f) {
      const auto far = hn::Gt(abs_r, hub);
      w = hn::IfThenElse(far, hn::Mul(lam, hn::Div(hub, hn::IfThenElse(far, abs_r, one))), lam);
    }
    w = hn::IfThenElseZero(ok, w);
    addRows(acc, J, r, w);
  }
  for (int i = 0; i < 21; ++i) sums.JtJ[i] += hn::GetLane(hn::SumOfLanes(d, acc[i]));
  for (int i = 0; i < 6; ++i) sums.Jtr[i] += hn::GetLane(hn::SumOfLanes(d, acc[21 + i]));
}

}  // namespace HWY_NAMESPACE
}  // namespace rgbdslam::icp_kernels
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace rgbdslam::icp_kernels {
HWY_EXPORT(TargetName);
HWY_EXPORT(AccumulateRow);
HWY_EXPORT(PhotometricRow);

void accumulateRow(const LevelView& src, const LevelView& dst, const PairGates& g, int v, int stride, RowSums& sums,
                   Pair* pairs, int* n_pairs) {
  if (simd::scalar()) return accumulateRowScalar(src, dst, g, v, stride, sums, pairs, n_pairs);
  HWY_DYNAMIC_DISPATCH(AccumulateRow)(src, dst, g, v, stride, sums, pairs, n_pairs);
}

void photometricRow(const IntensityView& t, const float* src_row, const Pair* pairs, int n, float lambda,
                    float huber_c, RowSums& sums) {
  if (simd::scalar()) return photometricRowScalar(t, src_row, pairs, n, lambda, huber_c, sums);
  HWY_DYNAMIC_DISPATCH(PhotometricRow)(t, src_row, pairs, n, lambda, huber_c, sums);
}

std::string target() { return simd::scalar() ? "scalar" : HWY_DYNAMIC_DISPATCH(TargetName)(); }

namespace {
const simd::KernelRegistration kIcp("odometry.projective_icp", &target);
}  // namespace
}  // namespace rgbdslam::icp_kernels
#endif  // HWY_ONCE
