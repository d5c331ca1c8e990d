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

/// Lanes of a float vector on this target.
HWY_INLINE int laneCount() { return static_cast<int>(hn::Lanes(DF())); }

/// The query's D coordinates, each broadcast to every lane: what the scans below compare their points with.
template <int D>
HWY_INLINE void broadcastQuery(const float* query, VF* q) {
  const DF df;
  for (int d = 0; d < D; ++d) q[d] = hn::Set(df, query[d]);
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
  const int N = laneCount();
  VF q[D];
  broadcastQuery<D>(query, q);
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

/// nearestImpl with ties broken by id (ids[j] of position j, not ascending): a lane takes a point that is strictly
/// nearer, or as near with a lower id; it keeps the id and the position. Lane ids start at -1, so a lane holding
/// only `start` never takes a tie.
template <int D>
HWY_INLINE NearestInRange nearestByIdImpl(const float* query, const float* const* rows, const int* ids, int count,
                                          float max_squared, bool* undecided) {
  const DF df;
  const DI di;
  const int N = laneCount();
  VF q[D];
  broadcastQuery<D>(query, q);
  const float start = nextFloatUp(max_squared);
  VF best = hn::Set(df, start);
  VI best_id = hn::Set(di, -1), best_position = best_id;
  VI position = hn::Iota(di, 0);
  const VI step = hn::Set(di, N);
  const auto take = [&](VF acc, VI id, hn::Mask<DF> valid) {
    const auto nearer =
        hn::And(valid, hn::Or(hn::Lt(acc, best), hn::And(hn::Eq(acc, best), hn::RebindMask(df, hn::Lt(id, best_id)))));
    const auto nearer_i = hn::RebindMask(di, nearer);
    best = hn::IfThenElse(nearer, acc, best);
    best_id = hn::IfThenElse(nearer_i, id, best_id);
    best_position = hn::IfThenElse(nearer_i, position, best_position);
    position = hn::Add(position, step);
  };
  const auto all = hn::FirstN(df, static_cast<size_t>(N));
  const std::int32_t* ids32 = reinterpret_cast<const std::int32_t*>(ids);
  int j = 0;
  for (; j + N <= count; j += N) take(distances<D>(q, rows, j), hn::LoadU(di, ids32 + j), all);
  if (kMaskedAccessIsSafe && j < count) {
    const auto lanes = hn::FirstN(df, static_cast<size_t>(count - j));
    take(distancesMasked<D>(q, rows, j, lanes), hn::MaskedLoad(hn::RebindMask(di, lanes), di, ids32 + j), lanes);
    j = count;
  }
  // Across the lanes without branches: the least distance, then the least id among the lanes holding it (ids are
  // unique within a list, so one lane), then that lane's position. Lanes without a candidate hold id -1.
  float minimum = start;
  int id = -1, at = -1;
  {
    const VF m = hn::MinOfLanes(df, best);
    const auto holds = hn::And(hn::RebindMask(di, hn::Eq(best, m)), hn::Gt(best_id, hn::Set(di, -1)));
    const VI none = hn::Set(di, std::numeric_limits<std::int32_t>::max());
    const VI least_id = hn::MinOfLanes(di, hn::IfThenElse(holds, best_id, none));
    const VI least_position =
        hn::MinOfLanes(di, hn::IfThenElse(hn::And(holds, hn::Eq(best_id, least_id)), best_position, none));
    if (hn::GetLane(least_id) != std::numeric_limits<std::int32_t>::max()) {
      minimum = hn::GetLane(m);
      id = hn::GetLane(least_id);
      at = hn::GetLane(least_position);
    }
  }
  for (; j < count; ++j) {  // only where masked loads are not safe
    const float dj = distanceOne<D>(query, rows, j);
    if (dj < minimum || (id >= 0 && dj == minimum && ids[j] < id)) {
      minimum = dj;
      id = ids[j];
      at = j;
    }
  }
  *undecided = at < 0 && std::isinf(max_squared) && count > 0;
  NearestInRange result;
  if (at >= 0) result = {at, minimum};
  return result;
}

/// Nearest (lowest position on ties) and the second smallest distance, no limit. Per lane: the smallest and the
/// second smallest of its points (second = min(second, max(best_before, acc)) covers both cases); over the lanes the
/// second is the smallest of all lanes' seconds and of the other lanes' bests.
template <int D>
HWY_INLINE NearestTwo nearestTwoImpl(const float* query, const float* const* rows, int count, bool* undecided) {
  const DF df;
  const DI di;
  const int N = laneCount();
  constexpr float kInf = std::numeric_limits<float>::infinity();
  VF q[D];
  broadcastQuery<D>(query, q);
  const VF inf = hn::Set(df, kInf);
  VF best = inf, second = inf;
  VI best_position = hn::Set(di, -1);
  VI position = hn::Iota(di, 0);
  const VI step = hn::Set(di, N);
  const auto take = [&](VF acc) {
    const auto nearer = hn::Lt(acc, best);
    second = hn::Min(second, hn::Max(best, acc));
    best = hn::IfThenElse(nearer, acc, best);
    best_position = hn::IfThenElse(hn::RebindMask(di, nearer), position, best_position);
    position = hn::Add(position, step);
  };
  int j = 0;
  for (; j + N <= count; j += N) take(distances<D>(q, rows, j));
  if (kMaskedAccessIsSafe && j < count) {
    const auto lanes = hn::FirstN(df, static_cast<size_t>(count - j));
    take(hn::IfThenElse(lanes, distancesMasked<D>(q, rows, j, lanes), inf));  // unused lanes: +inf, never taken
    j = count;
  }
  // Across the lanes without branches: the least distance, the lowest position among the lanes holding it (each
  // position is in one lane, so one winner), and the runner-up: every lane's second and every other lane's best.
  float minimum = kInf, runner_up = kInf;
  int at = -1;
  {
    const VF m = hn::MinOfLanes(df, best);
    const auto holds = hn::And(hn::RebindMask(di, hn::Eq(best, m)), hn::Gt(best_position, hn::Set(di, -1)));
    const std::size_t holders = hn::CountTrue(di, holds);
    auto winner = hn::RebindMask(df, holds);  // the one lane holding the minimum: no reduction of the positions
    if (holders > 0) minimum = hn::GetLane(m);
    if (holders == 1) {
      at = hn::ExtractLane(best_position, hn::FindKnownFirstTrue(di, holds));
    } else if (holders > 1) {  // a tie across lanes: the lowest position wins
      const VI none = hn::Set(di, std::numeric_limits<std::int32_t>::max());
      const VI least_position = hn::MinOfLanes(di, hn::IfThenElse(holds, best_position, none));
      winner = hn::RebindMask(df, hn::And(holds, hn::Eq(best_position, least_position)));
      at = hn::GetLane(least_position);
    }
    runner_up = hn::GetLane(hn::MinOfLanes(df, hn::Min(second, hn::IfThenElse(winner, inf, best))));
  }
  for (; j < count; ++j) {  // only where masked loads are not safe; later positions win only when strictly nearer
    const float dj = distanceOne<D>(query, rows, j);
    if (dj < minimum) {
      runner_up = minimum;
      minimum = dj;
      at = j;
    } else {
      runner_up = std::min(runner_up, dj);
    }
  }
  *undecided = at < 0 && count > 0;  // only infinite distances: the portable kernel settles it
  NearestTwo result;
  if (at >= 0) result = {at, minimum, runner_up};
  return result;
}

/// How many of the n floats of `a` are < below and how many are <= upto: on a sorted run, the two ends of
/// [below, upto] (like std::lower_bound / std::upper_bound, but one unit-stride pass without a dependent chain).
HWY_INLINE void countBoundsImpl(const float* a, int n, float below, float upto, int* lo, int* hi) {
  const DF df;
  const DI di;
  const int N = static_cast<int>(hn::Lanes(df));
  const VF vb = hn::Set(df, below), vu = hn::Set(df, upto);
  VI count_lo = hn::Zero(di), count_hi = hn::Zero(di);
  int j = 0;
  for (; j + N <= n; j += N) {
    const VF v = hn::LoadU(df, a + j);
    count_lo = hn::Sub(count_lo, hn::VecFromMask(di, hn::RebindMask(di, hn::Lt(v, vb))));  // true lanes are -1
    count_hi = hn::Sub(count_hi, hn::VecFromMask(di, hn::RebindMask(di, hn::Le(v, vu))));
  }
  int l = static_cast<int>(hn::GetLane(hn::SumOfLanes(di, count_lo)));
  int h = static_cast<int>(hn::GetLane(hn::SumOfLanes(di, count_hi)));
  for (; j < n; ++j) {
    l += a[j] < below;
    h += a[j] <= upto;
  }
  *lo = l;
  *hi = h;
}

template <int D>
HWY_INLINE void distancesImpl(const float* query, const float* const* rows, int count, float* out) {
  const DF df;
  const int N = laneCount();
  VF q[D];
  broadcastQuery<D>(query, q);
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
  const int N = laneCount();
  VF q[D];
  broadcastQuery<D>(query, q);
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
  NearestInRange NearestById##D(const float* query, const float* const* rows, const int* ids, int count,       \
                                float max_squared, bool* undecided) {                                           \
    return nearestByIdImpl<D>(query, rows, ids, count, max_squared, undecided);                                 \
  }                                                                                                              \
  NearestTwo NearestTwo##D(const float* query, const float* const* rows, int count, bool* undecided) {           \
    return nearestTwoImpl<D>(query, rows, count, undecided);                                                     \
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

void CountBounds(const float* a, int n, float below, float upto, int* lo, int* hi) {
  countBoundsImpl(a, n, below, upto, lo, hi);
}

/// The instruction set this copy was compiled for (what a dispatched call actually runs).
std::int64_t CompiledTarget() { return HWY_TARGET; }

}  // namespace rgbdslam::search_detail::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace rgbdslam::search_detail {

HWY_EXPORT(Nearest3);
HWY_EXPORT(Nearest6);
HWY_EXPORT(NearestById3);
HWY_EXPORT(NearestById6);
HWY_EXPORT(NearestTwo3);
HWY_EXPORT(NearestTwo6);
HWY_EXPORT(Distances3);
HWY_EXPORT(Distances6);
HWY_EXPORT(Within3);
HWY_EXPORT(Within6);
HWY_EXPORT(CompiledTarget);
HWY_EXPORT(CountBounds);

void hwyCountBounds(const float* a, int n, float below, float upto, int* lo, int* hi) {
  HWY_DYNAMIC_DISPATCH(CountBounds)(a, n, below, upto, lo, hi);
}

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
NearestInRange hwyNearestById<3>(const float* query, const float* const* rows, const int* ids, int count,
                                 float max_squared, bool* undecided) {
  return HWY_DYNAMIC_DISPATCH(NearestById3)(query, rows, ids, count, max_squared, undecided);
}
template <>
NearestInRange hwyNearestById<6>(const float* query, const float* const* rows, const int* ids, int count,
                                 float max_squared, bool* undecided) {
  return HWY_DYNAMIC_DISPATCH(NearestById6)(query, rows, ids, count, max_squared, undecided);
}
template <>
NearestTwo hwyNearestTwo<3>(const float* query, const float* const* rows, int count, bool* undecided) {
  return HWY_DYNAMIC_DISPATCH(NearestTwo3)(query, rows, count, undecided);
}
template <>
NearestTwo hwyNearestTwo<6>(const float* query, const float* const* rows, int count, bool* undecided) {
  return HWY_DYNAMIC_DISPATCH(NearestTwo6)(query, rows, count, undecided);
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
