// Highway kernels of the hypothesis grid (seed 001): the distance map's vertical row step and the likelihood of
// one hypothesis. Compiled once per x86 target; grid_kernels.h has the scalar references and the interface.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "odometry/grid_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include "core/gather-inl.h"

#include "odometry/grid_kernels.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/simd.h"

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::grid_kernels {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;
using simd_gather::HWY_NAMESPACE::Gather;

const char* TargetName() { return hwy::TargetName(HWY_TARGET); }

/// relaxFromRowScalar, N pixels at a time (the borders u = 0 and W - 1 by the scalar body).
void RelaxFromRow(std::int32_t* d, std::int32_t* f, const std::int32_t* od, const std::int32_t* of, int W) {
  const hn::ScalableTag<std::int32_t> di;
  const int N = int(hn::Lanes(di));
  if (W < N + 2) return relaxFromRowScalar(d, f, od, of, W);
  const auto one = hn::Set(di, 1);
  auto edge = [&](int u) {
    std::int32_t best = od[u], nearest = of[u];
    if (u > 0 && od[u - 1] < best) best = od[u - 1], nearest = of[u - 1];
    if (u + 1 < W && od[u + 1] < best) best = od[u + 1], nearest = of[u + 1];
    if (best + 1 < d[u]) d[u] = best + 1, f[u] = nearest;
  };
  edge(0);
  int u = 1;
  auto body = [&](int at) {
    auto best = hn::LoadU(di, od + at), nearest = hn::LoadU(di, of + at);
    const auto l = hn::LoadU(di, od + at - 1), r = hn::LoadU(di, od + at + 1);
    auto m = hn::Lt(l, best);
    best = hn::IfThenElse(m, l, best), nearest = hn::IfThenElse(m, hn::LoadU(di, of + at - 1), nearest);
    m = hn::Lt(r, best);
    best = hn::IfThenElse(m, r, best), nearest = hn::IfThenElse(m, hn::LoadU(di, of + at + 1), nearest);
    const auto cand = hn::Add(best, one), cur = hn::LoadU(di, d + at);
    m = hn::Lt(cand, cur);
    hn::StoreU(hn::IfThenElse(m, cand, cur), di, d + at);
    hn::StoreU(hn::IfThenElse(m, nearest, hn::LoadU(di, f + at)), di, f + at);
  };
  for (; u + N <= W - 1; u += N) body(u);
  if (u < W - 1) body(W - 1 - N);  // the last full vector overlaps: relaxing twice is idempotent
  edge(W - 1);
}

void NearestPointsRow(const NearestPointTable& t, int v, float* HWY_RESTRICT out) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  const int N = int(hn::Lanes(d)), W = t.width;
  const std::int32_t* HWY_RESTRICT nearest = t.nearest + std::size_t(v) * W;
  const auto inv_w = hn::Set(d, 1.0f / float(W)), fx = hn::Set(d, t.fx), fy = hn::Set(d, t.fy),
             cx = hn::Set(d, t.cx), cy = hn::Set(d, t.cy), zero = hn::Zero(d);
  const auto wi = hn::Set(di, W), one = hn::Set(di, 1), minus_one = hn::Set(di, -1);
  int u = 0;
  for (; u + N <= W; u += N) {
    const auto n = hn::LoadU(di, nearest + u);
    const auto has = hn::Gt(n, minus_one);  // (Highway 1.0 has no integer >=)
    const auto nn = hn::IfThenElseZero(has, n);  // a safe index where there is no feature
    auto nv = hn::ConvertTo(di, hn::Mul(hn::ConvertTo(d, nn), inv_w));
    nv = hn::IfThenElse(hn::Gt(hn::Mul(nv, wi), nn), hn::Sub(nv, one), nv);
    nv = hn::IfThenElse(hn::Lt(nn, hn::Mul(hn::Add(nv, one), wi)), nv, hn::Add(nv, one));
    const auto nu = hn::Sub(nn, hn::Mul(nv, wi));
    const auto fhas = hn::RebindMask(d, has);
    const auto z = hn::IfThenElseZero(fhas, Gather(d, t.depth, nn));
    const auto x = hn::IfThenElseZero(fhas, hn::Mul(hn::Div(hn::Sub(hn::ConvertTo(d, nu), cx), fx), z));
    const auto y = hn::IfThenElseZero(fhas, hn::Mul(hn::Div(hn::Sub(hn::ConvertTo(d, nv), cy), fy), z));
    hn::StoreInterleaved4(x, y, z, zero, d, out + 4 * std::size_t(u));
  }
  for (; u < W; ++u) {  // the tail by the scalar body
    const std::int32_t n = nearest[u];
    float* o = out + 4 * std::size_t(u);
    if (n < 0) {
      o[0] = o[1] = o[2] = o[3] = 0.0f;
      continue;
    }
    int nv = int(float(n) * (1.0f / float(W)));
    if (nv * W > n) --nv;
    if ((nv + 1) * W <= n) ++nv;
    const int nu = n - nv * W;
    const float z = t.depth[n];
    o[0] = (float(nu) - t.cx) / t.fx * z, o[1] = (float(nv) - t.cy) / t.fy * z, o[2] = z, o[3] = 0.0f;
  }
}

/// Loads (x, y, z) of the 4-float records at element offsets idx (multiples of 4) of b.
template <class D, class VI>
HWY_INLINE void GatherPoints(D d, const float* HWY_RESTRICT b, VI idx, hn::Vec<D>& nx, hn::Vec<D>& ny,
                             hn::Vec<D>& nz) {
#if (HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3 || HWY_TARGET == HWY_AVX3_DL)
  if constexpr (hn::MaxLanes(D()) == 8) {
    // Eight 16-byte loads and a 4x4 transpose per 128-bit lane: 1.6-2x faster than three vgatherdps on AMD.
    alignas(32) std::int32_t at_store[8];
    hn::Store(idx, hn::RebindToSigned<D>(), at_store);
    // Read back through memory: one store and eight plain loads beat eight vpextrd (two uops each), which the
    // compiler would otherwise turn the reads into.
    const volatile std::int32_t* at = at_store;
    const __m256 r0 = _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_load_ps(b + at[0])), _mm_load_ps(b + at[4]), 1);
    const __m256 r1 = _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_load_ps(b + at[1])), _mm_load_ps(b + at[5]), 1);
    const __m256 r2 = _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_load_ps(b + at[2])), _mm_load_ps(b + at[6]), 1);
    const __m256 r3 = _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_load_ps(b + at[3])), _mm_load_ps(b + at[7]), 1);
    const __m256 t0 = _mm256_unpacklo_ps(r0, r1), t1 = _mm256_unpacklo_ps(r2, r3);
    const __m256 t2 = _mm256_unpackhi_ps(r0, r1), t3 = _mm256_unpackhi_ps(r2, r3);
    nx = hn::Vec<D>{_mm256_shuffle_ps(t0, t1, 0x44)};
    ny = hn::Vec<D>{_mm256_shuffle_ps(t0, t1, 0xEE)};
    nz = hn::Vec<D>{_mm256_shuffle_ps(t2, t3, 0x44)};
    return;
  }
#endif
  nx = Gather(d, b, idx);
  ny = Gather(d, b + 1, idx);
  nz = Gather(d, b + 2, idx);
}

/// float -> int32 by truncation for values known to be in range (here: pixel coordinates clamped to the image),
/// without the out-of-range fix-ups of hn::ConvertTo (five ops instead of one on x86).
template <class DI, class V>
HWY_INLINE hn::Vec<DI> TruncateInRange(DI di, V v) {
#if (HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3 || HWY_TARGET == HWY_AVX3_DL)
  if constexpr (hn::MaxLanes(DI()) == 8) return hn::Vec<DI>{_mm256_cvttps_epi32(v.raw)};
#endif
#if HWY_ARCH_X86
  if constexpr (hn::MaxLanes(DI()) == 4 && sizeof(v.raw) == 16) return hn::Vec<DI>{_mm_cvttps_epi32(v.raw)};
#endif
  return hn::ConvertTo(di, v);
}

/// The lanes' sum in the order of likelihoodScalar: ((a0 + a4) + (a2 + a6)) + ((a1 + a5) + (a3 + a7)) for 8
/// lanes, (a0 + a2) + (a1 + a3) for 4 (SumOfLanes' order is the target's own).
template <class D, class V>
HWY_INLINE float SumInFixedOrder(D d, V acc) {
#if HWY_TARGET != HWY_SCALAR
  if constexpr (hn::MaxLanes(D()) == 8) {
    const hn::Half<D> dh;
    const auto b = hn::Add(hn::LowerHalf(dh, acc), hn::UpperHalf(dh, acc));
    const auto c = hn::Add(b, hn::Shuffle1032(b));
    return hn::GetLane(hn::Add(c, hn::Shuffle2301(c)));
  } else if constexpr (hn::MaxLanes(D()) == 4) {
    const auto c = hn::Add(acc, hn::Shuffle1032(acc));
    return hn::GetLane(hn::Add(c, hn::Shuffle2301(c)));
  } else
#endif
  {
    alignas(64) float a[hn::MaxLanes(D())];
    hn::Store(acc, d, a);
    float sum = 0;
    for (std::size_t i = 0; i < hn::Lanes(d); ++i) sum += a[i];
    return sum;
  }
}

KernelShape Shape() {
  const hn::CappedTag<float, 8> d;
#if HWY_NATIVE_FMA
  return {int(hn::Lanes(d)), true};
#else
  return {int(hn::Lanes(d)), false};
#endif
}

double Likelihood(const Samples& cur, const float* HWY_RESTRICT zx, const float* HWY_RESTRICT zy,
                  const float* HWY_RESTRICT zz, float ox, float oy, float oz, const Projection& p, float alpha,
                  float* HWY_RESTRICT s, double at_least) {
  // At most 8 lanes: contours are padded to multiples of 8 (an AVX-512 CPU runs the 256-bit AVX3 ops here).
  const hn::CappedTag<float, 8> d;
  const hn::RebindToSigned<decltype(d)> di;
  const int N = int(hn::Lanes(d));
  const auto vox = hn::Set(d, ox), voy = hn::Set(d, oy), voz = hn::Set(d, oz);
  const auto fx = hn::Set(d, p.fx), fy = hn::Set(d, p.fy);
  const auto cx = hn::Set(d, p.cx + 0.5f), cy = hn::Set(d, p.cy + 0.5f);  // +0.5: truncation rounds
  const auto zero = hn::Zero(d), half = hn::Set(d, 0.5f), mu = hn::Set(d, p.max_u + 0.5f),
             mv = hn::Set(d, p.max_v + 0.5f), cap = hn::Set(d, p.cap), zmin = hn::Set(d, kMinDepth),
             one = hn::Set(d, 1.0f);
  const auto width = hn::Set(di, p.width);
  const auto log2e = hn::Set(d, 1.44269504088896341f), lo = hn::Set(d, -80.0f * 1.44269504088896341f);
  const auto neg_alpha = hn::Set(d, -alpha);
  const auto lane = hn::Iota(di, 0);
  auto total = zero;
  // N contours at a time: their distance sums s (Eq. 2), then their terms of Eq. (3) in one vector, summed per
  // lane (contour c in lane c % N). Pruning (PruningBound): once the exact terms of the groups so far plus
  // bounds of the rest fall below at_least, so does the likelihood.
  PruningBound bound(at_least, cur.total_length);
  for (int c0 = 0; c0 < cur.contours; c0 += N) {
    const int c1 = std::min(c0 + N, cur.contours);
    for (int c = c0; c < c1; ++c) {
      auto acc = zero;
      for (int j = cur.contour_begin[c]; j < cur.contour_begin[c + 1]; j += N) {
        const auto qx = hn::Add(hn::LoadU(d, zx + j), vox);
        const auto qy = hn::Add(hn::LoadU(d, zy + j), voy);
        const auto qz = hn::Add(hn::LoadU(d, zz + j), voz);
        const auto ok = hn::Gt(qz, zmin);
        // 1 / qz by a (correctly rounded) division, so every target and the scalar twin give the same bits (a
        // reciprocal estimate differs between AVX2 and AVX-512 and between CPU makers). A lane with qz <= zmin
        // scores the cap whatever it projects to, so max(qz, zmin) only keeps its index in range.
        const auto inv = hn::Div(one, hn::Max(qz, zmin));
        const auto u = hn::Min(hn::Max(hn::MulAdd(hn::Mul(fx, qx), inv, cx), half), mu);
        const auto v = hn::Min(hn::Max(hn::MulAdd(hn::Mul(fy, qy), inv, cy), half), mv);
        const auto idx =
            hn::ShiftLeft<2>(hn::Add(hn::Mul(TruncateInRange(di, v), width), TruncateInRange(di, u)));
        hn::Vec<decltype(d)> nx, ny, nz;
        GatherPoints(d, p.nearest, idx, nx, ny, nz);
        const auto dx = hn::Sub(nx, qx), dy = hn::Sub(ny, qy), dz = hn::Sub(nz, qz);
        const auto d2 = hn::MulAdd(dx, dx, hn::MulAdd(dy, dy, hn::Mul(dz, dz)));
        const auto dist = hn::Min(hn::Sqrt(d2), cap);
        const auto valid = hn::And(ok, hn::Gt(nz, zero));
        acc = hn::MulAdd(hn::LoadU(d, cur.weight + j), hn::IfThenElse(valid, dist, cap), acc);
      }
      s[c] = SumInFixedOrder(d, acc);
      if (bound.active() && bound.below(s[c], cur.contour_length_padded[c], alpha, c + 1 == cur.contours))
        return -1.0;
    }
    // Eq. (3) for these contours (s and the lengths are padded with zero / one; the padding is masked off).
    const auto len = hn::LoadU(d, cur.contour_length_padded + c0);
    const auto x = hn::Max(hn::Mul(hn::Mul(neg_alpha, hn::Div(hn::LoadU(d, s + c0), len)), log2e), lo);
    const auto k = hn::Floor(x), f = hn::Sub(x, k);
    auto poly = hn::Set(d, 0.000154034659f);
    for (const float coef : {0.00133335581f, 0.00961812911f, 0.0555041087f, 0.240226507f, 0.693147182f, 1.0f})
      poly = hn::MulAdd(poly, f, hn::Set(d, coef));
    const auto e = hn::BitCast(d, hn::Add(hn::BitCast(di, poly), hn::ShiftLeft<23>(hn::NearestInt(k))));
    const auto in_range = hn::RebindMask(d, hn::Lt(hn::Add(hn::Set(di, c0), lane), hn::Set(di, cur.contours)));
    total = hn::Add(total, hn::IfThenElseZero(in_range, hn::Mul(len, e)));
    if (bound.active() && c1 < cur.contours) {
      alignas(64) float t[8];
      hn::Store(total, d, t);
      double exact = 0;
      for (int i = 0; i < N; ++i) exact += t[i];
      bound.groupDone(exact);
    }
  }
  alignas(64) float t[8];
  hn::Store(total, d, t);
  double sum = 0;
  for (int i = 0; i < N; ++i) sum += t[i];
  return sum / cur.total_length;
}

}  // namespace HWY_NAMESPACE
}  // namespace rgbdslam::grid_kernels
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace rgbdslam::grid_kernels {
HWY_EXPORT(TargetName);
HWY_EXPORT(RelaxFromRow);
HWY_EXPORT(Likelihood);
HWY_EXPORT(NearestPointsRow);
HWY_EXPORT(Shape);

KernelShape likelihoodShape() {
  if (simd::scalar()) return {8, true};
  return HWY_DYNAMIC_DISPATCH(Shape)();
}

// The twin of Likelihood, lane by lane (compiled with -ffp-contract=off, so only the explicit std::fma fuses).
double likelihoodScalar(const Samples& cur, const float* zx, const float* zy, const float* zz, float ox, float oy,
                        float oz, const Projection& p, float alpha, float* s, KernelShape shape, double at_least) {
  const int N = shape.lanes;
  if (N < 1 || N > 16) fail("grid likelihood twin: {} lanes (1..16)", N);
  auto madd = [&](float a, float b, float c) { return shape.fma ? std::fma(a, b, c) : a * b + c; };
  const float cx = p.cx + 0.5f, cy = p.cy + 0.5f, mu = p.max_u + 0.5f, mv = p.max_v + 0.5f;
  float acc[16], total[16];
  std::fill(total, total + N, 0.0f);
  PruningBound bound(at_least, cur.total_length);
  for (int c0 = 0; c0 < cur.contours; c0 += N) {
    const int c1 = std::min(c0 + N, cur.contours);
    for (int c = c0; c < c1; ++c) {
      std::fill(acc, acc + N, 0.0f);
      for (int j = cur.contour_begin[c]; j < cur.contour_begin[c + 1]; ++j) {
        const float qx = zx[j] + ox, qy = zy[j] + oy, qz = zz[j] + oz;
        const bool ok = qz > kMinDepth;
        const float inv = 1.0f / std::max(qz, kMinDepth);
        const float u = std::min(std::max(madd(p.fx * qx, inv, cx), 0.5f), mu);
        const float v = std::min(std::max(madd(p.fy * qy, inv, cy), 0.5f), mv);
        const float* n = p.nearest + 4 * (std::size_t(int(v)) * p.width + std::size_t(int(u)));
        const float dx = n[0] - qx, dy = n[1] - qy, dz = n[2] - qz;
        const float dist = std::min(std::sqrt(madd(dx, dx, madd(dy, dy, dz * dz))), p.cap);
        const float value = ok && n[2] > 0.0f ? dist : p.cap;
        float& a = acc[(j - cur.contour_begin[c]) % N];
        a = madd(cur.weight[j], value, a);
      }
      if (N == 8) {
        s[c] = ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]));
      } else if (N == 4) {
        s[c] = (acc[0] + acc[2]) + (acc[1] + acc[3]);
      } else {
        s[c] = 0.0f;
        for (int i = 0; i < N; ++i) s[c] += acc[i];
      }
      if (bound.active() && bound.below(s[c], cur.contour_length_padded[c], alpha, c + 1 == cur.contours))
        return -1.0;  // the kernel's pruning test
    }
    // Eq. (3) per contour: exp by 2^k * polynomial(2^f) as in the kernel, summed per lane (contour c in lane c % N).
    for (int c = c0; c < c1; ++c) total[c % N] += contourTerm(s[c], cur.contour_length_padded[c], alpha, shape.fma);
    if (bound.active() && c1 < cur.contours) {
      double exact = 0;
      for (int i = 0; i < N; ++i) exact += total[i];
      bound.groupDone(exact);
    }
  }
  double sum = 0;
  for (int i = 0; i < N; ++i) sum += total[i];
  return sum / cur.total_length;
}

void nearestPointsRow(const NearestPointTable& t, int v, float* out) {
  if (simd::scalar()) return nearestPointsRowScalar(t, v, out);
  HWY_DYNAMIC_DISPATCH(NearestPointsRow)(t, v, out);
}

void relaxFromRow(std::int32_t* d, std::int32_t* f, const std::int32_t* od, const std::int32_t* of, int W) {
  if (simd::scalar()) return relaxFromRowScalar(d, f, od, of, W);
  HWY_DYNAMIC_DISPATCH(RelaxFromRow)(d, f, od, of, W);
}

double likelihood(const Samples& cur, const float* zx, const float* zy, const float* zz, float ox, float oy,
                  float oz, const Projection& p, float alpha, float* s, double at_least) {
  return HWY_DYNAMIC_DISPATCH(Likelihood)(cur, zx, zy, zz, ox, oy, oz, p, alpha, s, at_least);
}

std::string target() { return simd::scalar() ? "scalar" : HWY_DYNAMIC_DISPATCH(TargetName)(); }

namespace {
const simd::KernelRegistration kDistanceMap("grid.distance_map", &target);
const simd::KernelRegistration kScoring("grid.hypothesis_scoring", &target);
}  // namespace
}  // namespace rgbdslam::grid_kernels
#endif  // HWY_ONCE
