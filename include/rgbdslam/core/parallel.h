#pragma once
// Thin TBB helpers so algorithm code reads like the paper, not like the scheduler (as KISS-ICP does).
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <utility>

namespace rgbdslam {

/// Calls body(i) for i in [begin, end), in parallel.
template <class Body>
void parallelFor(int begin, int end, Body&& body, int grain = 1) {
  tbb::parallel_for(tbb::blocked_range<int>(begin, end, grain), [&](const tbb::blocked_range<int>& r) {
    for (int i = r.begin(); i != r.end(); ++i) body(i);
  });
}

/// Reduces accumulate(i, acc) over [begin, end) starting from identity; join(a, b) merges partials.
/// The result is deterministic only up to floating-point reassociation.
template <class T, class Accumulate, class Join>
T parallelReduce(int begin, int end, const T& identity, Accumulate&& accumulate, Join&& join, int grain = 1) {
  return tbb::parallel_reduce(
      tbb::blocked_range<int>(begin, end, grain), identity,
      [&](const tbb::blocked_range<int>& r, T acc) {
        for (int i = r.begin(); i != r.end(); ++i) accumulate(i, acc);
        return acc;
      },
      [&](T a, const T& b) { return join(std::move(a), b); });
}

}  // namespace rgbdslam
