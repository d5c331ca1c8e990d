// The 1-NN scan kernels (see nearest_kernel.h): the portable ones, and the dispatch to the Highway ones of
// nearest_kernel_hwy.cpp (SSE4 / AVX2 / AVX-512 chosen at run time, or forced by RGBDSLAM_SIMD).
#include "nearest_kernel.h"

#include <algorithm>
#include <atomic>
#include <cmath>

#include "rgbdslam/search/nearest_neighbour.h"
#include "scan.h"

#include <hwy/targets.h>

#include <cctype>
#include <cstdlib>
#include <iterator>
#include <string>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/simd.h"

namespace rgbdslam::search_detail {
namespace {

std::atomic<bool> g_vector_enabled{true};

/// The portable kernels' common loop: the squared distances of the points, a chunk at a time into a buffer (the
/// loop the compiler vectorises), handed to visit(position, squared distance) in order.
template <int D, class Visit>
void forEachSquaredDistance(const float* query, const float* const* rows, int count, Visit&& visit) {
  constexpr int kChunk = 256;
  float distances[kChunk];
  for (int start = 0; start < count; start += kChunk) {
    const int n = std::min(kChunk, count - start);
    const float* chunk_rows[D];
    for (int d = 0; d < D; ++d) chunk_rows[d] = rows[d] + start;
    squaredDistancesPortable<D>(query, chunk_rows, n, distances);
    for (int j = 0; j < n; ++j) visit(start + j, distances[j]);
  }
}

/// Portable: the distances (forEachSquaredDistance), then a scalar minimum.
template <int D>
NearestInRange nearestPortable(const float* query, const float* const* rows, int count, float max_squared) {
  NearestInRange best;
  forEachSquaredDistance<D>(query, rows, count, [&](int j, float dj) {
    // First qualifying point, then strictly nearer ones: the lowest position wins a tie.
    if (dj <= max_squared && (best.position < 0 || dj < best.squared_distance)) best = {j, dj};
  });
  return best;
}

template <int D>
NearestInRange nearestByIdPortable(const float* query, const float* const* rows, const int* ids, int count,
                                   float max_squared) {
  NearestInRange best;
  int best_id = -1;
  forEachSquaredDistance<D>(query, rows, count, [&](int j, float dj) {
    const int id = ids[j];
    if (dj <= max_squared &&
        (best.position < 0 || dj < best.squared_distance || (dj == best.squared_distance && id < best_id))) {
      best = {j, dj};
      best_id = id;
    }
  });
  return best;
}

template <int D>
NearestTwo nearestTwoPortable(const float* query, const float* const* rows, int count) {
  NearestTwo best;
  forEachSquaredDistance<D>(query, rows, count, [&](int j, float dj) {
    if (best.position < 0 || dj < best.first) {  // the first point, then strictly nearer ones
      best.second = best.first;
      best.first = dj;
      best.position = j;
    } else {
      best.second = std::min(best.second, dj);
    }
  });
  return best;
}

template <int D>
int withinPortable(const float* query, const float* const* rows, int count, float max_squared, int* out) {
  int found = 0;
  forEachSquaredDistance<D>(query, rows, count, [&](int j, float dj) {
    out[found] = j;  // branch-free compaction
    found += dj <= max_squared;
  });
  return found;
}

/// Which SIMD path runs: "scalar" (the portable kernels) or a Highway target. The CPU's own set is read once,
/// before any forcing (SetSupportedTargetsForTest changes what hwy::SupportedTargets() reports).
struct SimdTarget {
  const char* name;
  std::int64_t target;
};
constexpr SimdTarget kSimdTargets[] = {{"avx512", HWY_AVX3}, {"avx2", HWY_AVX2}, {"sse4", HWY_SSE4}};

std::int64_t cpuTargets() {
  static const std::int64_t targets = hwy::SupportedTargets();
  return targets;
}

bool cpuHasVector() {
  for (const SimdTarget& t : kSimdTargets)
    if (cpuTargets() & t.target) return true;
  return false;
}

/// One vocabulary with every other kernel (core/simd.h: auto|scalar|sse4|avx2|avx512). A path the CPU lacks is
/// an Error when asked for by name (setSearchSimdPath); from RGBDSLAM_SIMD it is capped to the best the CPU runs
/// below it, as simd::setPath caps the other kernels, so one setting never means two things.
void applySimdPath(const std::string& name, bool cap_to_cpu) {
  const simd::Path path = name.empty() ? simd::Path::Auto : simd::parsePath(name);
  if (path == simd::Path::Scalar) {
    g_vector_enabled.store(false);
    hwy::SetSupportedTargetsForTest(HWY_STATIC_TARGET);
    hwy::GetChosenTarget().Update(hwy::SupportedTargets());
    return;
  }
  if (path == simd::Path::Auto) {
    g_vector_enabled.store(true);
    hwy::SetSupportedTargetsForTest(0);  // the CPU's own set
    hwy::GetChosenTarget().Update(hwy::SupportedTargets());
    return;
  }
  const std::int64_t cpu = cpuTargets();
  const char* wanted = simd::pathName(path);
  bool at_or_below = false;  // kSimdTargets lists the best first
  for (const SimdTarget& t : kSimdTargets) {
    at_or_below = at_or_below || std::string(t.name) == wanted;
    if (!at_or_below) continue;
    if (cpu & t.target) {
      g_vector_enabled.store(true);
      hwy::SetSupportedTargetsForTest(t.target);
      hwy::GetChosenTarget().Update(hwy::SupportedTargets());
      return;
    }
    if (!cap_to_cpu) break;
  }
  if (cap_to_cpu) return applySimdPath("scalar", false);  // no vector set at or below the asked-for one
  std::string have = "scalar";
  for (const SimdTarget& u : kSimdTargets)
    if (cpu & u.target) have += std::string(", ") + u.name;
  fail("RGBDSLAM_SIMD / SIMD path '{}': this CPU does not support it (available: {})", name, have);
}

/// RGBDSLAM_SIMD=auto|scalar|sse4|avx2|avx512, applied once before the first scan.
bool simdPathFromEnvironment() {
  (void)cpuTargets();
  if (const char* env = std::getenv("RGBDSLAM_SIMD"); env != nullptr && *env != '\0') applySimdPath(env, true);
  return true;
}

bool useVector() {
  static const bool initialised = simdPathFromEnvironment();
  (void)initialised;
  return g_vector_enabled.load(std::memory_order_relaxed) && cpuHasVector();
}

}  // namespace

constexpr bool vectorised(int D) { return D == 3 || D == 6; }

template <int D>
NearestInRange nearestInRows(const float* query, const float* const* rows, int count, float max_squared) {
  if constexpr (vectorised(D)) {
    if (useVector()) {
      bool undecided = false;
      const NearestInRange r = hwyNearest<D>(query, rows, count, max_squared, &undecided);
      if (!undecided) return r;
    }
  }
  return nearestPortable<D>(query, rows, count, max_squared);
}

template <int D>
NearestInRange nearestByIdInRows(const float* query, const float* const* rows, const int* ids, int count,
                                 float max_squared) {
  if constexpr (vectorised(D)) {
    if (useVector()) {
      bool undecided = false;
      const NearestInRange r = hwyNearestById<D>(query, rows, ids, count, max_squared, &undecided);
      if (!undecided) return r;
    }
  }
  return nearestByIdPortable<D>(query, rows, ids, count, max_squared);
}

template <int D>
NearestTwo nearestTwoInRows(const float* query, const float* const* rows, int count) {
  if constexpr (vectorised(D)) {
    if (useVector()) {
      bool undecided = false;
      const NearestTwo r = hwyNearestTwo<D>(query, rows, count, &undecided);
      if (!undecided) return r;
    }
  }
  return nearestTwoPortable<D>(query, rows, count);
}

template <int D>
void squaredDistancesInRows(const float* query, const float* const* rows, int count, float* out) {
  if constexpr (vectorised(D)) {
    if (useVector()) return hwyDistances<D>(query, rows, count, out);
  }
  squaredDistancesPortable<D>(query, rows, count, out);
}

template <int D>
int withinInRows(const float* query, const float* const* rows, int count, float max_squared, int* out) {
  if constexpr (vectorised(D)) {
    if (useVector()) return hwyWithin<D>(query, rows, count, max_squared, out);
  }
  return withinPortable<D>(query, rows, count, max_squared, out);
}

void countBounds(const float* a, int n, float below, float upto, int* lo, int* hi) {
  if (useVector()) return hwyCountBounds(a, n, below, upto, lo, hi);
  int l = 0, h = 0;
  for (int j = 0; j < n; ++j) {
    l += a[j] < below;
    h += a[j] <= upto;
  }
  *lo = l;
  *hi = h;
}

bool vectorKernelsAvailable() { return cpuHasVector(); }
bool vectorKernelsEnabled() { return useVector(); }
void setVectorKernelsEnabled(bool enabled) { g_vector_enabled.store(enabled); }

#define RGBDSLAM_KERNEL_INSTANTIATE(D)                                                               \
  template NearestInRange nearestInRows<D>(const float*, const float* const*, int, float);           \
  template NearestInRange nearestByIdInRows<D>(const float*, const float* const*, const int*, int, float); \
  template NearestTwo nearestTwoInRows<D>(const float*, const float* const*, int);                  \
  template void squaredDistancesInRows<D>(const float*, const float* const*, int, float*);          \
  template int withinInRows<D>(const float*, const float* const*, int, float, int*);
RGBDSLAM_SEARCH_DIMENSIONS(RGBDSLAM_KERNEL_INSTANTIATE)

}  // namespace rgbdslam::search_detail

namespace rgbdslam {
bool searchVectorKernelsAvailable() { return search_detail::vectorKernelsAvailable(); }
void setSearchVectorKernelsEnabled(bool enabled) { search_detail::setVectorKernelsEnabled(enabled); }

std::vector<std::string> searchSimdPaths() {
  std::vector<std::string> paths{"scalar"};
  // Ascending: the best last (kSimdTargets lists the best first).
  for (auto t = std::rbegin(search_detail::kSimdTargets); t != std::rend(search_detail::kSimdTargets); ++t)
    if (search_detail::cpuTargets() & t->target) paths.emplace_back(t->name);
  return paths;
}

void setSearchSimdPath(const std::string& path) {
  (void)search_detail::useVector();  // the environment first, so a later call wins
  search_detail::applySimdPath(path, false);
}

namespace {
/// run.json `simd.kernels` (core/simd.h): the instruction set the scans dispatch to, in the other kernels' words.
std::string searchKernelTarget() {
  return search_detail::useVector() ? search_detail::hwyDispatchedTarget() : std::string("scalar");
}
const simd::KernelRegistration kNearestScan("search.nearest_scan", &searchKernelTarget);
}  // namespace

std::string searchSimdPath() {
  if (!search_detail::useVector()) return "scalar";
  std::string t = search_detail::hwyDispatchedTarget();
  for (auto& c : t) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return t == "avx3" ? "avx512" : t;
}
}  // namespace rgbdslam
