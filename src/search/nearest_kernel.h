#pragma once
// The 1-NN scan kernel of the brute-force runs in seed 000 Sect. 3.3 / 4.2 (first tier: nearest representative;
// second tier: nearest entry of one contiguous list of the permuted database; also the construction's
// landmark-to-representative mapping and the plain brute force). Vector versions (Google Highway, one source
// compiled for SSE4, AVX2 and AVX-512, the best the CPU has chosen at run time; the running minimum kept in
// registers, no distance buffer) serve D = 3 and 6; a portable version the rest, and any D when the path is
// forced to "scalar" (RGBDSLAM_SIMD=scalar). All perform exactly squaredDistance()'s operations (subtract,
// multiply, add, coordinate by coordinate; the module is compiled with -ffp-contract=off so no multiply-add is
// fused), so every kernel returns the same point and the same distance bit for bit.
#include <bit>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace rgbdslam::search_detail {

/// The next float above a non-negative x (+inf stays +inf): std::nextafter without the libm call, which showed
/// up in profiles of the per-query scans.
inline float nextFloatUp(float x) {
  if (!(x < std::numeric_limits<float>::infinity())) return x;
  return std::bit_cast<float>(std::bit_cast<std::uint32_t>(x) + 1u);
}

/// Result of a scan: position within the scanned range (-1: none) and its squared distance.
struct NearestInRange {
  int position = -1;
  float squared_distance = std::numeric_limits<float>::infinity();
};

/// The nearest of the `count` points whose coordinate d is rows[d][j], j = 0..count-1, with squared distance
/// <= max_squared; on equal distances the lowest position. {-1, +inf} when none qualifies.
template <int D>
NearestInRange nearestInRows(const float* query, const float* const* rows, int count, float max_squared);

/// The same with ties broken by id instead of position: ids[j] is the id of position j (ids need not ascend);
/// among the points with the smallest squared distance <= max_squared the one with the lowest id wins. Returns
/// {position, squared distance}, {-1, +inf} when none qualifies. Serves the pruned
/// list scan of rbc-approx, whose lists are sorted by distance to their representative, not by id.
template <int D>
NearestInRange nearestByIdInRows(const float* query, const float* const* rows, const int* ids, int count,
                                 float max_squared);

/// Nearest of the `count` points with no limit (lowest position on ties, exactly like nearestInRows with an
/// infinite limit) and the second smallest squared distance of the set (equal to the first on a tie; +inf for one
/// point). The first tier of rbc-approx with the per-query memory (see NearestNeighbourSearch::nearestWithMemory).
struct NearestTwo {
  int position = -1;
  float first = std::numeric_limits<float>::infinity();
  float second = std::numeric_limits<float>::infinity();
};
template <int D>
NearestTwo nearestTwoInRows(const float* query, const float* const* rows, int count);

/// *lo = how many of a[0, n) are < below, *hi = how many are <= upto (on a sorted run: the ends of the slots with
/// values in [below, upto]). Integer counts of exact comparisons: every path gives the same.
void countBounds(const float* a, int n, float below, float upto, int* lo, int* hi);

/// Squared distances of the `count` points to query into out[0, count), like squaredDistances() in scan.h.
template <int D>
void squaredDistancesInRows(const float* query, const float* const* rows, int count, float* out);

/// Writes the positions j (ascending) of the `count` points with squared distance <= max_squared to out and
/// returns how many there are; out must hold count entries.
template <int D>
int withinInRows(const float* query, const float* const* rows, int count, float max_squared, int* out);

/// Which kernel runs: true = a vector one (any Highway target above the baseline). Tests switch it off to compare.
bool vectorKernelsAvailable();
bool vectorKernelsEnabled();
void setVectorKernelsEnabled(bool enabled);

/// The Highway kernels (nearest_kernel_hwy.cpp), D = 3 and 6 only. *undecided: the vector scan found nothing below
/// an infinite limit (only infinite distances), which the portable kernel settles.
template <int D>
NearestInRange hwyNearest(const float* query, const float* const* rows, int count, float max_squared,
                          bool* undecided);
template <int D>
NearestInRange hwyNearestById(const float* query, const float* const* rows, const int* ids, int count,
                              float max_squared, bool* undecided);
template <int D>
NearestTwo hwyNearestTwo(const float* query, const float* const* rows, int count, bool* undecided);
void hwyCountBounds(const float* a, int n, float below, float upto, int* lo, int* hi);
template <int D>
void hwyDistances(const float* query, const float* const* rows, int count, float* out);
template <int D>
int hwyWithin(const float* query, const float* const* rows, int count, float max_squared, int* out);
/// Highway's name of the target a dispatched call runs now ("AVX2", "AVX3" = AVX-512, "SSE4", "EMU128", ...).
std::string hwyDispatchedTarget();

}  // namespace rgbdslam::search_detail
