#pragma once
// Thin TBB helpers so algorithm code reads like the paper, not like the scheduler (as KISS-ICP does).
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <utility>
#ifdef RGBDSLAM_TSAN
#include <tbb/global_control.h>
#endif

namespace rgbdslam {

#ifdef RGBDSLAM_TSAN
/// ThreadSanitizer builds (preset tsan) run TBB's loops on the calling thread: Debian's TBB is not instrumented,
/// so TSan cannot see the synchronisation of its joins and reports the data-parallel loop bodies as races with
/// whatever reuses their memory afterwards. What TSan then checks is our own threading: the back-end's handler
/// threads, the bounded queues, the frame reader, the ROS node's worker.
inline tbb::global_control tsan_serial_tbb{tbb::global_control::max_allowed_parallelism, 1};
#endif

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
