// The 1-NN scan kernels (see nearest_kernel.h): a portable one and an AVX-512 one selected at run time. The
// AVX-512 code sits in functions with a target attribute, so the rest of the build stays baseline x86-64 and the
// binary still runs on CPUs without AVX-512.
#include "nearest_kernel.h"

#include <algorithm>
#include <atomic>
#include <cmath>

#include "rgbdslam/search/nearest_neighbour.h"
#include "scan.h"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
// GCC 12's AVX-512 headers build unmasked intrinsics from _mm512_undefined_*(), which -Wuninitialized flags at
// every use (GCC bug 105593); the warning is about the header, not this code.
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#define RGBDSLAM_HAVE_AVX512_KERNELS 1
#else
#define RGBDSLAM_HAVE_AVX512_KERNELS 0
#endif

namespace rgbdslam::search_detail {
namespace {

std::atomic<bool> g_vector_enabled{true};

/// Portable: distances of a chunk into a buffer (the loop the compiler vectorises), then a scalar minimum.
template <int D>
NearestInRange nearestPortable(const float* query, const float* const* rows, int count, float max_squared) {
  constexpr int kChunk = 256;
  float distances[kChunk];
  NearestInRange best;
  for (int start = 0; start < count; start += kChunk) {
    const int n = std::min(kChunk, count - start);
    const float* chunk_rows[D];
    for (int d = 0; d < D; ++d) chunk_rows[d] = rows[d] + start;
    squaredDistancesPortable<D>(query, chunk_rows, n, distances);
    for (int j = 0; j < n; ++j) {
      // First qualifying point, then strictly nearer ones: the lowest position wins a tie.
      if (distances[j] <= max_squared && (best.position < 0 || distances[j] < best.squared_distance)) {
        best.position = start + j;
        best.squared_distance = distances[j];
      }
    }
  }
  return best;
}

template <int D>
int withinPortable(const float* query, const float* const* rows, int count, float max_squared, int* out) {
  constexpr int kChunk = 256;
  float distances[kChunk];
  int found = 0;
  for (int start = 0; start < count; start += kChunk) {
    const int n = std::min(kChunk, count - start);
    const float* chunk_rows[D];
    for (int d = 0; d < D; ++d) chunk_rows[d] = rows[d] + start;
    squaredDistancesPortable<D>(query, chunk_rows, n, distances);
    for (int j = 0; j < n; ++j) {
      out[found] = start + j;  // branch-free compaction
      found += distances[j] <= max_squared;
    }
  }
  return found;
}

#if RGBDSLAM_HAVE_AVX512_KERNELS

template <int D>
__attribute__((target("avx512f"))) inline __m512 distances16(const __m512* q, const float* const* rows, int j,
                                                             __mmask16 lanes) {
  __m512 t = _mm512_sub_ps(q[0], _mm512_maskz_loadu_ps(lanes, rows[0] + j));
  __m512 acc = _mm512_mul_ps(t, t);  // = 0 + t * t exactly, as squaredDistance() starts
#pragma GCC unroll 16
  for (int d = 1; d < D; ++d) {
    t = _mm512_sub_ps(q[d], _mm512_maskz_loadu_ps(lanes, rows[d] + j));
    acc = _mm512_add_ps(acc, _mm512_mul_ps(t, t));
  }
  return acc;
}

/// Per lane, the nearer of two (distance, position) candidates; the lower position on equal distances.
__attribute__((target("avx512f"))) inline void mergeLanes(__m512& best, __m512i& position, __m512 other,
                                                         __m512i other_position) {
  const __mmask16 take = _mm512_cmp_ps_mask(other, best, _CMP_LT_OQ) |
                         (_mm512_cmp_ps_mask(other, best, _CMP_EQ_OQ) &
                          _mm512_cmplt_epi32_mask(other_position, position));
  best = _mm512_mask_mov_ps(best, take, other);
  position = _mm512_mask_mov_epi32(position, take, other_position);
}

/// Two interleaved sets of 16 lanes (even and odd 16-point blocks, so the compare / select chains of consecutive
/// blocks do not wait on each other) each keep the first strict minimum of their points; the answer is the
/// minimum over the lanes with the lowest position. Lanes start at the next float above max_squared, so
/// "< start" means "<= max_squared".
template <int D>
__attribute__((target("avx512f"))) NearestInRange nearestAvx512(const float* query, const float* const* rows,
                                                                 int count, float max_squared) {
  __m512 q[D];
  for (int d = 0; d < D; ++d) q[d] = _mm512_set1_ps(query[d]);
  const float start = nextFloatUp(max_squared);
  __m512 best = _mm512_set1_ps(start), best_odd = best;
  __m512i best_position = _mm512_set1_epi32(-1), best_position_odd = best_position;
  __m512i position = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  const __m512i step = _mm512_set1_epi32(16), step2 = _mm512_set1_epi32(32);
  int j = 0;
  for (; j + 32 <= count; j += 32) {
    const __m512 acc = distances16<D>(q, rows, j, 0xFFFF);
    const __m512 acc_odd = distances16<D>(q, rows, j + 16, 0xFFFF);
    const __mmask16 nearer = _mm512_cmp_ps_mask(acc, best, _CMP_LT_OQ);
    const __mmask16 nearer_odd = _mm512_cmp_ps_mask(acc_odd, best_odd, _CMP_LT_OQ);
    best = _mm512_mask_mov_ps(best, nearer, acc);
    best_odd = _mm512_mask_mov_ps(best_odd, nearer_odd, acc_odd);
    best_position = _mm512_mask_mov_epi32(best_position, nearer, position);
    best_position_odd = _mm512_mask_mov_epi32(best_position_odd, nearer_odd, _mm512_add_epi32(position, step));
    position = _mm512_add_epi32(position, step2);
  }
  for (; j < count; j += 16) {
    const __mmask16 lanes = count - j >= 16 ? __mmask16(0xFFFF) : static_cast<__mmask16>((1u << (count - j)) - 1u);
    const __m512 acc = distances16<D>(q, rows, j, lanes);
    const __mmask16 nearer = _mm512_mask_cmp_ps_mask(lanes, acc, best, _CMP_LT_OQ);
    best = _mm512_mask_mov_ps(best, nearer, acc);
    best_position = _mm512_mask_mov_epi32(best_position, nearer, position);
    position = _mm512_add_epi32(position, step);
  }
  mergeLanes(best, best_position, best_odd, best_position_odd);
  // Horizontal minima by shuffles (GCC 12's _mm512_reduce_* intrinsics trip -Wuninitialized).
  __m512 all_min = _mm512_min_ps(best, _mm512_shuffle_f32x4(best, best, _MM_SHUFFLE(1, 0, 3, 2)));
  all_min = _mm512_min_ps(all_min, _mm512_shuffle_f32x4(all_min, all_min, _MM_SHUFFLE(2, 3, 0, 1)));
  all_min = _mm512_min_ps(all_min, _mm512_permute_ps(all_min, _MM_SHUFFLE(1, 0, 3, 2)));
  all_min = _mm512_min_ps(all_min, _mm512_permute_ps(all_min, _MM_SHUFFLE(2, 3, 0, 1)));
  const float minimum = _mm512_cvtss_f32(all_min);
  if (!(minimum < start)) {
    // Nothing within the limit -- or, with no limit, only infinite distances, which "<= +inf" keeps: the
    // portable kernel settles that rare case.
    if (std::isinf(max_squared) && count > 0) return nearestPortable<D>(query, rows, count, max_squared);
    return {};
  }
  const __mmask16 at_minimum = _mm512_cmp_ps_mask(best, all_min, _CMP_EQ_OQ);
  if ((at_minimum & (at_minimum - 1)) == 0) {
    // One lane holds the minimum (the usual case): read its position directly.
    alignas(64) int positions[16];
    _mm512_store_si512(positions, best_position);
    return {positions[__builtin_ctz(at_minimum)], minimum};
  }
  __m512i p = _mm512_mask_mov_epi32(_mm512_set1_epi32(std::numeric_limits<int>::max()), at_minimum, best_position);
  p = _mm512_min_epi32(p, _mm512_shuffle_i32x4(p, p, _MM_SHUFFLE(1, 0, 3, 2)));
  p = _mm512_min_epi32(p, _mm512_shuffle_i32x4(p, p, _MM_SHUFFLE(2, 3, 0, 1)));
  p = _mm512_min_epi32(p, _mm512_shuffle_epi32(p, _MM_PERM_BADC));
  p = _mm512_min_epi32(p, _mm512_shuffle_epi32(p, _MM_PERM_CDAB));
  return {_mm_cvtsi128_si32(_mm512_castsi512_si128(p)), minimum};
}

template <int D>
__attribute__((target("avx512f"))) void squaredDistancesAvx512(const float* query, const float* const* rows,
                                                               int count, float* out) {
  __m512 q[D];
  for (int d = 0; d < D; ++d) q[d] = _mm512_set1_ps(query[d]);
  int j = 0;
  for (; j + 16 <= count; j += 16) _mm512_storeu_ps(out + j, distances16<D>(q, rows, j, 0xFFFF));
  if (j < count) {
    const __mmask16 lanes = static_cast<__mmask16>((1u << (count - j)) - 1u);
    _mm512_mask_storeu_ps(out + j, lanes, distances16<D>(q, rows, j, lanes));
  }
}

template <int D>
__attribute__((target("avx512f"))) int withinAvx512(const float* query, const float* const* rows, int count,
                                                    float max_squared, int* out) {
  __m512 q[D];
  for (int d = 0; d < D; ++d) q[d] = _mm512_set1_ps(query[d]);
  const __m512 limit = _mm512_set1_ps(max_squared);
  __m512i position = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  const __m512i step = _mm512_set1_epi32(16);
  int found = 0;
  for (int j = 0; j < count; j += 16) {
    const __mmask16 lanes = count - j >= 16 ? __mmask16(0xFFFF) : static_cast<__mmask16>((1u << (count - j)) - 1u);
    const __mmask16 inside = _mm512_mask_cmp_ps_mask(lanes, distances16<D>(q, rows, j, lanes), limit, _CMP_LE_OQ);
    _mm512_mask_compressstoreu_epi32(out + found, inside, position);
    found += __builtin_popcount(inside);
    position = _mm512_add_epi32(position, step);
  }
  return found;
}

bool cpuHasAvx512() {
  static const bool has = __builtin_cpu_supports("avx512f");
  return has;
}

#else

template <int D>
__attribute__((target("avx512f"))) int withinAvx512(const float* query, const float* const* rows, int count,
                                                    float max_squared, int* out) {
  __m512 q[D];
  for (int d = 0; d < D; ++d) q[d] = _mm512_set1_ps(query[d]);
  const __m512 limit = _mm512_set1_ps(max_squared);
  __m512i position = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  const __m512i step = _mm512_set1_epi32(16);
  int found = 0;
  for (int j = 0; j < count; j += 16) {
    const __mmask16 lanes = count - j >= 16 ? __mmask16(0xFFFF) : static_cast<__mmask16>((1u << (count - j)) - 1u);
    const __mmask16 inside = _mm512_mask_cmp_ps_mask(lanes, distances16<D>(q, rows, j, lanes), limit, _CMP_LE_OQ);
    _mm512_mask_compressstoreu_epi32(out + found, inside, position);
    found += __builtin_popcount(inside);
    position = _mm512_add_epi32(position, step);
  }
  return found;
}

bool cpuHasAvx512() { return false; }

#endif

bool useVector() { return cpuHasAvx512() && g_vector_enabled.load(std::memory_order_relaxed); }

}  // namespace

template <int D>
NearestInRange nearestInRows(const float* query, const float* const* rows, int count, float max_squared) {
#if RGBDSLAM_HAVE_AVX512_KERNELS
  if (useVector()) return nearestAvx512<D>(query, rows, count, max_squared);
#endif
  return nearestPortable<D>(query, rows, count, max_squared);
}

template <int D>
void squaredDistancesInRows(const float* query, const float* const* rows, int count, float* out) {
#if RGBDSLAM_HAVE_AVX512_KERNELS
  if (useVector()) return squaredDistancesAvx512<D>(query, rows, count, out);
#endif
  squaredDistancesPortable<D>(query, rows, count, out);
}

template <int D>
int withinInRows(const float* query, const float* const* rows, int count, float max_squared, int* out) {
#if RGBDSLAM_HAVE_AVX512_KERNELS
  if (useVector()) return withinAvx512<D>(query, rows, count, max_squared, out);
#endif
  return withinPortable<D>(query, rows, count, max_squared, out);
}

bool vectorKernelsAvailable() { return cpuHasAvx512(); }
bool vectorKernelsEnabled() { return useVector(); }
void setVectorKernelsEnabled(bool enabled) { g_vector_enabled.store(enabled); }

#define RGBDSLAM_KERNEL_INSTANTIATE(D)                                                               \
  template NearestInRange nearestInRows<D>(const float*, const float* const*, int, float);           \
  template void squaredDistancesInRows<D>(const float*, const float* const*, int, float*);          \
  template int withinInRows<D>(const float*, const float* const*, int, float, int*);
RGBDSLAM_SEARCH_DIMENSIONS(RGBDSLAM_KERNEL_INSTANTIATE)

}  // namespace rgbdslam::search_detail

namespace rgbdslam {
bool searchVectorKernelsAvailable() { return search_detail::vectorKernelsAvailable(); }
void setSearchVectorKernelsEnabled(bool enabled) { search_detail::setVectorKernelsEnabled(enabled); }
}  // namespace rgbdslam
