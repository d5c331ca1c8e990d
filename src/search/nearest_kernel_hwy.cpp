// The vector 1-NN scan kernels of nearest_kernel.h (seed 000 Sect. 3.3 / 4.2: the brute-force primitives of both
// RBC tiers, the construction's landmark-to-representative mapping and plain brute force), written once with
// Google Highway and compiled for SSE4, AVX2 and AVX-512 (HWY_AVX3); the best one the CPU supports is chosen at run
// time (HWY_DYNAMIC_DISPATCH), so the binary stays baseline x86-64. Every kernel performs exactly
// squaredDistance()'s operations (subtract, multiply, add, coordinate by coordinate; no fused multiply-add: the
// module is compiled with -ffp-contract=off and only Mul / Add are used), so each returns the same point and the
// same distance bit for bit as the portable twin in nearest_kernel.cpp (tested per target in test_search).
// Dimensions 3 (Eq. 3) and 6 (Eq. 4) are vectorised; the others use the portable kernels.

// Fewer targets, less compile time: SSSE3 adds nothing over SSE4 here, AVX3_DL nothing over AVX3.
#ifndef HWY_DISABLED_TARGETS
#define HWY_DISABLED_TARGETS (HWY_SSSE3 | HWY_AVX3_DL)
#endif

#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "nearest_kernel_hwy.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

#include "nearest_kernel.h"

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::search_detail::HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

using DF = hn::ScalableTag<float>;
using DI = hn::RebindToSigned<DF>;
using VF = hn::Vec<DF>;
using VI = hn::Vec<DI>;

/// Whether MaskedLoad / BlendedStore touch only the selected lanes (AVX2 vmaskmov, AVX-512 masks). On SSE4 they
/// load / store the whole vector, which may cross the end of a row: there the tails are done point by point.
constexpr bool kMaskedAccessIsSafe = HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3 || HWY_TARGET == HWY_AVX3_DL;

/// One point's squared distance, in squaredDistance()'s order (0 + t0 * t0 = t0 * t0 exactly).
template <int D>
HWY_INLINE float distanceOne(const float* query, const float* const* rows, int j) {
  float acc = 0.0f;
  for (int d = 0; d < D; ++d) {
    const float t = query[d] - rows[d][j];
    acc += t * t;
  }
  return acc;
}

/// Squared distances of the lanes at rows[.][j, j + Lanes): sum over d of (q_d - p_d)^2, in squaredDistance()'s
/// order (acc = t0 * t0, then acc = acc + t * t).
template <int D>
HWY_INLINE VF distances(const VF* q, const float* const* rows, int j) {
  const DF df;
  VF t = hn::Sub(q[0], hn::LoadU(df, rows[0] + j));
  VF acc = hn::Mul(t, t);
  for (int d = 1; d < D; ++d) {
    t = hn::Sub(q[d], hn::LoadU(df, rows[d] + j));
    acc = hn::Add(acc, hn::Mul(t, t));
  }
  return acc;
}

/// The same for the first `lanes` points at j (masked loads: on AVX2 / AVX-512 nothing past the rows is read;
/// elsewhere MaskedLoad is an aligned full load, so only kMaskedAccessIsSafe targets call this).
template <int D>
HWY_INLINE VF distancesMasked(const VF* q, const float* const* rows, int j, hn::Mask<DF> lanes) {
  const DF df;
  VF t = hn::Sub(q[0], hn::MaskedLoad(lanes, df, rows[0] + j));
  VF acc = hn::Mul(t, t);
  for (int d = 1; d < D; ++d) {
    t = hn::Sub(q[d], hn::MaskedLoad(lanes, df, rows[d] + j));
    acc = hn::Add(acc, hn::Mul(t, t));
  }
  return acc;
}

/// Two interleaved sets of lanes (even and odd blocks, so the compare / select chains of consecutive blocks do not
/// wait on each other) each keep the first strict minimum of their points; the answer is the minimum over the
/// lanes, the lowest position on ties. Lanes start at the next float above max_squared, so "< start" means
/// "<= max_squared".
template <int D>
HWY_INLINE NearestInRange nearestImpl(const float* query, const float* const* rows, int count, float max_squared,
                                      bool* undecided) {
  const DF df;
  const DI di;
  const int N = static_cast<int>(hn::Lanes(df));
  VF q[D];
  for (int d = 0; d < D; ++d) q[d] = hn::Set(df, query[d]);
  const float start = nextFloatUp(max_squared);
  VF best = hn::Set(df, start), best_odd = best;
  VI best_position = hn::Set(di, -1), best_position_odd = best_position;
  VI position = hn::Iota(di, 0);
  const VI step = hn::Set(di, N), step2 = hn::Set(di, 2 * N);
  int j = 0;
  for (; j + 2 * N <= count; j += 2 * N) {
    const VF acc = distances<D>(q, rows, j);
    const VF acc_odd = distances<D>(q, rows, j + N);
    const auto nearer = hn::Lt(acc, best);
    const auto nearer_odd = hn::Lt(acc_odd, best_odd);
    best = hn::IfThenElse(nearer, acc, best);
    best_odd = hn::IfThenElse(nearer_odd, acc_odd, best_odd);
    best_position = hn::IfThenElse(hn::RebindMask(di, nearer), position, best_position);
    best_position_odd = hn::IfThenElse(hn::RebindMask(di, nearer_odd), hn::Add(position, step), best_position_odd);
    position = hn::Add(position, step2);
  }
  for (; j + N <= count; j += N) {
    const VF acc = distances<D>(q, rows, j);
    const auto nearer = hn::Lt(acc, best);
    best = hn::IfThenElse(nearer, acc, best);
    best_position = hn::IfThenElse(hn::RebindMask(di, nearer), position, best_position);
    position = hn::Add(position, step);
  }
  if (kMaskedAccessIsSafe && j < count) {
    // MaskedLoad may be an aligned full load on other targets; on these it touches the selected lanes only.
    const auto lanes = hn::FirstN(df, static_cast<size_t>(count - j));
    const VF acc = distancesMasked<D>(q, rows, j, lanes);
    const auto nearer = hn::And(lanes, hn::Lt(acc, best));
    best = hn::IfThenElse(nearer, acc, best);
    best_position = hn::IfThenElse(hn::RebindMask(di, nearer), position, best_position);
    j = count;
  }
  // Horizontal step over the 2 N lanes (at most 32): minimum distance, then the lowest position holding it.
  HWY_ALIGN float d_lanes[2 * HWY_MAX_BYTES / sizeof(float)];
  HWY_ALIGN std::int32_t p_lanes[2 * HWY_MAX_BYTES / sizeof(std::int32_t)];
  hn::Store(best, df, d_lanes);
  hn::Store(best_odd, df, d_lanes + N);
  hn::Store(best_position, di, p_lanes);
  hn::Store(best_position_odd, di, p_lanes + N);
  NearestInRange result;
  float minimum = start;
  int at = -1;
  for (int l = 0; l < 2 * N; ++l) {
    if (p_lanes[l] < 0) continue;
    if (d_lanes[l] < minimum || (d_lanes[l] == minimum && p_lanes[l] < at)) {
      minimum = d_lanes[l];
      at = p_lanes[l];
    }
  }
  for (; j < count; ++j) {  // only where masked loads are not safe; later positions win only when strictly nearer
    const float dj = distanceOne<D>(query, rows, j);
    if (dj < minimum) {
      minimum = dj;
      at = j;
    }
  }
  // Nothing below start: nothing within the limit -- or, with no limit, only infinite distances, which
  // "<= +inf" keeps: the caller's portable kernel settles that rare case.
  *undecided = at < 0 && std::isinf(max_squared) && count > 0;
  if (at >= 0) result = {at, minimum};
  return result;
}

template <int D>
HWY_INLINE void distancesImpl(const float* query, const float* const* rows, int count, float* out) {
  const DF df;
  const int N = static_cast<int>(hn::Lanes(df));
  VF q[D];
  for (int d = 0; d < D; ++d) q[d] = hn::Set(df, query[d]);
  int j = 0;
  for (; j + N <= count; j += N) hn::StoreU(distances<D>(q, rows, j), df, out + j);
  if (kMaskedAccessIsSafe && j < count) {
    const auto lanes = hn::FirstN(df, static_cast<size_t>(count - j));
    hn::BlendedStore(distancesMasked<D>(q, rows, j, lanes), lanes, df, out + j);
  } else {
    for (; j < count; ++j) out[j] = distanceOne<D>(query, rows, j);
  }
}

template <int D>
HWY_INLINE int withinImpl(const float* query, const float* const* rows, int count, float max_squared, int* out) {
  const DF df;
  const DI di;
  const int N = static_cast<int>(hn::Lanes(df));
  VF q[D];
  for (int d = 0; d < D; ++d) q[d] = hn::Set(df, query[d]);
  const VF limit = hn::Set(df, max_squared);
  VI position = hn::Iota(di, 0);
  const VI step = hn::Set(di, N);
  int found = 0;
  int j = 0;
  for (; j < count; j += N) {
    const bool full = j + N <= count;
    if (!kMaskedAccessIsSafe && !full) break;  // the rest point by point, below
    const auto lanes = hn::FirstN(df, static_cast<size_t>(count - j));
    const VF acc = full ? distances<D>(q, rows, j) : distancesMasked<D>(q, rows, j, lanes);
    const auto inside = hn::And(lanes, hn::Le(acc, limit));
    // Writes only the selected lanes: out holds count entries, no more.
    found += static_cast<int>(
        hn::CompressBlendedStore(position, hn::RebindMask(di, inside), di, reinterpret_cast<std::int32_t*>(out) + found));
    position = hn::Add(position, step);
  }
  for (; j < count; ++j) {
    out[found] = j;  // branch-free compaction, like the portable kernel
    found += distanceOne<D>(query, rows, j) <= max_squared;
  }
  return found;
}

// Plain functions per dimension for HWY_EXPORT (which takes no templates).
#define RGBDSLAM_HWY_KERNELS(D)                                                                                  \
  NearestInRange Nearest##D(const float* query, const float* const* rows, int count, float max_squared,          \
                            bool* undecided) {                                                                   \
    return nearestImpl<D>(query, rows, count, max_squared, undecided);                                           \
  }                                                                                                              \
  void Distances##D(const float* query, const float* const* rows, int count, float* out) {                       \
    distancesImpl<D>(query, rows, count, out);                                                                   \
  }                                                                                                              \
  int Within##D(const float* query, const float* const* rows, int count, float max_squared, int* out) {          \
    return withinImpl<D>(query, rows, count, max_squared, out);                                                  \
  }
RGBDSLAM_HWY_KERNELS(3)
RGBDSLAM_HWY_KERNELS(6)
#undef RGBDSLAM_HWY_KERNELS

/// The instruction set this copy was compiled for (what a dispatched call actually runs).
std::int64_t CompiledTarget() { return HWY_TARGET; }

}  // namespace rgbdslam::search_detail::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace rgbdslam::search_detail {

HWY_EXPORT(Nearest3);
HWY_EXPORT(Nearest6);
HWY_EXPORT(Distances3);
HWY_EXPORT(Distances6);
HWY_EXPORT(Within3);
HWY_EXPORT(Within6);
HWY_EXPORT(CompiledTarget);

std::string hwyDispatchedTarget() { return hwy::TargetName(HWY_DYNAMIC_DISPATCH(CompiledTarget)()); }

template <>
NearestInRange hwyNearest<3>(const float* query, const float* const* rows, int count, float max_squared,
                             bool* undecided) {
  return HWY_DYNAMIC_DISPATCH(Nearest3)(query, rows, count, max_squared, undecided);
}
template <>
NearestInRange hwyNearest<6>(const float* query, const float* const* rows, int count, float max_squared,
                             bool* undecided) {
  return HWY_DYNAMIC_DISPATCH(Nearest6)(query, rows, count, max_squared, undecided);
}
template <>
void hwyDistances<3>(const float* query, const float* const* rows, int count, float* out) {
  HWY_DYNAMIC_DISPATCH(Distances3)(query, rows, count, out);
}
template <>
void hwyDistances<6>(const float* query, const float* const* rows, int count, float* out) {
  HWY_DYNAMIC_DISPATCH(Distances6)(query, rows, count, out);
}
template <>
int hwyWithin<3>(const float* query, const float* const* rows, int count, float max_squared, int* out) {
  return HWY_DYNAMIC_DISPATCH(Within3)(query, rows, count, max_squared, out);
}
template <>
int hwyWithin<6>(const float* query, const float* const* rows, int count, float max_squared, int* out) {
  return HWY_DYNAMIC_DISPATCH(Within6)(query, rows, count, max_squared, out);
}

}  // namespace rgbdslam::search_detail
#endif  // HWY_ONCE
