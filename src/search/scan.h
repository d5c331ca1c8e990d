#pragma once
// Internal kernels shared by the backends: chunked SoA distance computation and a sorted k-best list.
#include <algorithm>
#include <limits>

#include "nearest_kernel.h"
#include "rgbdslam/search/nearest_neighbour.h"

namespace rgbdslam::search_detail {

/// Squared distances from query to the `count` points whose coordinate d is rows[d][j] into out[0, count). The
/// coordinate loop is unrolled so the point loop is unit-stride in every row and vectorises (one pass, one store
/// per point); per point it performs exactly squaredDistance()'s operations, in the same order.
template <int D>
inline void squaredDistancesPortable(const float* query, const float* const* rows_in, int count,
                                     float* __restrict out) {
  const float* __restrict rows[D];
  float q[D];
  for (int d = 0; d < D; ++d) {
    rows[d] = rows_in[d];
    q[d] = query[d];
  }
  for (int j = 0; j < count; ++j) {
    float acc = 0.0f;
#pragma GCC unroll 16
    for (int d = 0; d < D; ++d) {
      const float t = q[d] - rows[d][j];
      acc += t * t;
    }
    out[j] = acc;
  }
}

/// The same for points[begin, begin + count), by the fastest kernel of nearest_kernel.h (identical results).
template <int D>
inline void squaredDistances(const float* query, const SoaPoints<D>& points, int begin, int count, float* out) {
  const float* rows[D];
  for (int d = 0; d < D; ++d) rows[d] = points.row(d) + begin;
  squaredDistancesInRows<D>(query, rows, count, out);
}

/// Nearest of points[begin, end) within max_squared (lowest position on ties), position relative to begin.
template <int D>
inline NearestInRange nearestInRange(const float* query, const SoaPoints<D>& points, int begin, int end,
                                     float max_squared) {
  const float* rows[D];
  for (int d = 0; d < D; ++d) rows[d] = points.row(d) + begin;
  return nearestInRows<D>(query, rows, end - begin, max_squared);
}

/// The k best (squared distance, index) pairs seen so far, ascending, in a caller's slot array pre-filled with
/// {-1, +inf}. Candidates farther than max_squared are refused; equal distances order by index.
class KBest {
 public:
  KBest(Neighbour* slots, int k, float max_squared) : slots_(slots), k_(k), max_squared_(max_squared) {}

  /// Squared distance a candidate must not exceed to be worth offering (ties may still win on index).
  float bound() const { return count_ < k_ ? max_squared_ : slots_[k_ - 1].squared_distance; }
  int count() const { return count_; }
  bool full() const { return count_ == k_; }

  void offer(int index, float squared_distance) {
    if (!(squared_distance <= max_squared_)) return;
    int i;
    if (count_ == k_) {
      const Neighbour& worst = slots_[k_ - 1];
      if (!before(squared_distance, index, worst)) return;
      i = k_ - 1;
    } else {
      i = count_++;
    }
    while (i > 0 && before(squared_distance, index, slots_[i - 1])) {
      slots_[i] = slots_[i - 1];
      --i;
    }
    slots_[i] = {index, squared_distance};
  }

 private:
  static bool before(float d, int index, const Neighbour& other) {
    return d < other.squared_distance || (d == other.squared_distance && index < other.index);
  }
  Neighbour* slots_;
  int k_;
  int count_ = 0;
  float max_squared_;
};

/// Offers points[begin, end) to best; ids maps a position to the reported index (nullptr: the position itself).
template <int D>
inline void scanRange(const float* query, const SoaPoints<D>& points, int begin, int end, const int* ids,
                      KBest& best) {
  constexpr int kChunk = 256;
  float distances[kChunk];
  for (int start = begin; start < end; start += kChunk) {
    const int count = std::min(kChunk, end - start);
    squaredDistances<D>(query, points, start, count, distances);
    float bound = best.bound();
    for (int j = 0; j < count; ++j) {
      if (distances[j] <= bound) {
        best.offer(ids ? ids[start + j] : start + j, distances[j]);
        bound = best.bound();
      }
    }
  }
}

/// Index of the smallest of values[0, n) (first one on ties).
inline int argMin(const float* values, int n) {
  int best = 0;
  for (int i = 1; i < n; ++i)
    if (values[i] < values[best]) best = i;
  return best;
}

}  // namespace rgbdslam::search_detail
