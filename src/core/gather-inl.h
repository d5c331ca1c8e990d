// Gathers for the Highway kernels (included by each *_simd.cpp after <hwy/highway.h>, once per target: Highway's
// "-inl.h" pattern).
//
// A gather costs per element it loads: on this project's AMD EPYC (Zen 4) a 16-lane AVX-512 gather of 32-bit
// values took ~0.3 ns per element, an 8-lane AVX2 one ~0.4-0.56 ns, with each vector's lanes within 2 KiB of an
// L2-resident array (docs/mapping.md, Twelfth and Thirteenth rounds). Two things follow:
// - Where a kernel reads two adjacent values per lane (a voxel's two words, the x and y of a packed xyz point, the
//   left and right pixels of a bilinear cell), one 64-bit element per lane loads both: half the elements of two
//   32-bit gathers, for the same values (so the same results, bit for bit).
// - On the AVX2 target the gathers are eight scalar loads inserted into the vector (Gather, GatherBytes, and
//   GatherAdjacent's eight 64-bit loads): 0.43 against 0.56 ns per element on that CPU, and AMD's Zen 2 / Zen 3
//   (AVX2 only) gather instructions are slower still, while on Intel's AVX2 cores the two are about even. The
//   values, and so the results, are the same as the gather instruction's. AVX-512 keeps the instruction (as fast
//   as scalar loads there).
#if defined(RGBDSLAM_CORE_GATHER_INL_H_) == defined(HWY_TARGET_TOGGLE)
#ifdef RGBDSLAM_CORE_GATHER_INL_H_
#undef RGBDSLAM_CORE_GATHER_INL_H_
#else
#define RGBDSLAM_CORE_GATHER_INL_H_
#endif

#include <hwy/highway.h>

#include <cstdint>
#include <cstring>

#include "rgbdslam/core/simd.h"

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::simd_gather {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

#if HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3
namespace detail {
template <class T>
HWY_INLINE std::int32_t Load32(const T* HWY_RESTRICT p) {
  std::int32_t v;
  std::memcpy(&v, p, 4);
  return v;
}
template <class T>
HWY_INLINE std::int64_t Load64(const T* HWY_RESTRICT p) {
  std::int64_t v;
  std::memcpy(&v, p, 8);
  return v;
}
/// The eight 32-bit lanes of `v` as four 64-bit halves (lane 2k in the low half of q[k]).
HWY_INLINE void Quads(__m256i v, std::int64_t q[4]) {
  const __m128i lo = _mm256_castsi256_si128(v), hi = _mm256_extracti128_si256(v, 1);
  q[0] = _mm_cvtsi128_si64(lo), q[1] = _mm_extract_epi64(lo, 1);
  q[2] = _mm_cvtsi128_si64(hi), q[3] = _mm_extract_epi64(hi, 1);
}
HWY_INLINE std::int32_t Lo(std::int64_t q) { return std::int32_t(q); }
HWY_INLINE std::int32_t Hi(std::int64_t q) { return std::int32_t(q >> 32); }
#if HWY_TARGET == HWY_AVX2
/// The 32-bit values at base + step * offset[i] (bytes), as a vector.
template <int kStep, class T>
HWY_INLINE __m256i Loads(const T* HWY_RESTRICT base, __m256i offsets) {
  const auto* b = reinterpret_cast<const std::uint8_t*>(base);
  std::int64_t q[4];
  Quads(offsets, q);
  const auto at = [&](std::int32_t i) { return Load32(b + std::ptrdiff_t(i) * kStep); };
  __m128i x = _mm_cvtsi32_si128(at(Lo(q[0])));
  x = _mm_insert_epi32(x, at(Hi(q[0])), 1);
  x = _mm_insert_epi32(x, at(Lo(q[1])), 2);
  x = _mm_insert_epi32(x, at(Hi(q[1])), 3);
  __m128i y = _mm_cvtsi32_si128(at(Lo(q[2])));
  y = _mm_insert_epi32(y, at(Hi(q[2])), 1);
  y = _mm_insert_epi32(y, at(Lo(q[3])), 2);
  y = _mm_insert_epi32(y, at(Hi(q[3])), 3);
  return _mm256_inserti128_si256(_mm256_castsi128_si256(x), y, 1);
}
#endif
/// The four 32-bit values at base + step * offset[i], i < 4, as a 128-bit vector.
template <int kStep, class T>
HWY_INLINE __m128i Loads4(const T* HWY_RESTRICT base, __m128i offsets) {
  const auto* b = reinterpret_cast<const std::uint8_t*>(base);
  const std::int64_t q0 = _mm_cvtsi128_si64(offsets), q1 = _mm_extract_epi64(offsets, 1);
  const auto at = [&](std::int32_t i) { return Load32(b + std::ptrdiff_t(i) * kStep); };
  __m128i x = _mm_cvtsi32_si128(at(Lo(q0)));
  x = _mm_insert_epi32(x, at(Hi(q0)), 1);
  x = _mm_insert_epi32(x, at(Lo(q1)), 2);
  return _mm_insert_epi32(x, at(Hi(q1)), 3);
}
/// A full vector of 32-bit lanes (8 on AVX2, 16 on AVX-512).
template <class D>
constexpr bool kEmulated = sizeof(hn::TFromD<D>) == 4 && hn::MaxLanes(D()) == HWY_LANES(std::int32_t);
#if HWY_TARGET == HWY_AVX3
template <int kStep, class T>
HWY_INLINE __m512i Loads(const T* HWY_RESTRICT base, __m512i offsets) {
  __m512i r = _mm512_castsi128_si512(Loads4<kStep>(base, _mm512_castsi512_si128(offsets)));
  r = _mm512_inserti32x4(r, Loads4<kStep>(base, _mm512_extracti32x4_epi32(offsets, 1)), 1);
  r = _mm512_inserti32x4(r, Loads4<kStep>(base, _mm512_extracti32x4_epi32(offsets, 2)), 2);
  return _mm512_inserti32x4(r, Loads4<kStep>(base, _mm512_extracti32x4_epi32(offsets, 3)), 3);
}
#endif
}  // namespace detail
#endif

/// base[index] for each lane (32-bit lanes): hn::GatherIndex, on AVX2 as scalar loads (see the top).
template <class D>
HWY_INLINE hn::Vec<D> Gather(D d, const hn::TFromD<D>* HWY_RESTRICT base, hn::Vec<hn::RebindToSigned<D>> index) {
#if HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3
  if constexpr (detail::kEmulated<D>) if (::rgbdslam::simd::detail::gather_loads) {
    const hn::RebindToSigned<D> di;
    return hn::BitCast(d, hn::Vec<decltype(di)>{detail::Loads<sizeof(hn::TFromD<D>)>(base, index.raw)});
  }
#endif
  return hn::GatherIndex(d, base, index);
}

/// The 32-bit value at byte offset offset[i] from base, for each lane: hn::GatherOffset, on AVX2 as scalar loads.
template <class D>
HWY_INLINE hn::Vec<D> GatherBytes(D d, const hn::TFromD<D>* HWY_RESTRICT base, hn::Vec<hn::RebindToSigned<D>> offset) {
#if HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3
  if constexpr (detail::kEmulated<D>) if (::rgbdslam::simd::detail::gather_loads) {
    const hn::RebindToSigned<D> di;
    return hn::BitCast(d, hn::Vec<decltype(di)>{detail::Loads<1>(base, offset.raw)});
  }
#endif
  return hn::GatherOffset(d, base, offset);
}

/// first = base[index], second = base[index + 1] for each lane (32-bit lanes; `base` needs only its own alignment).
template <class D>
HWY_INLINE void GatherAdjacent(D d, const hn::TFromD<D>* HWY_RESTRICT base, hn::Vec<hn::RebindToSigned<D>> index,
                               hn::Vec<D>& first, hn::Vec<D>& second) {
  static_assert(sizeof(hn::TFromD<D>) == 4, "32-bit lanes");
#if HWY_TARGET == HWY_SCALAR
  first = hn::GatherIndex(d, base, index), second = hn::GatherIndex(d, base + 1, index);
#else
#if HWY_TARGET == HWY_AVX2
  if constexpr (detail::kEmulated<D>) if (::rgbdslam::simd::detail::gather_loads) {
    // Each lane's pair as one 64-bit load, two lanes per 128 bits; then the pairs' first and second values.
    std::int64_t q[4];
    detail::Quads(index.raw, q);
    const auto pair = [&](std::int32_t i) { return detail::Load64(base + i); };
    const auto two = [&](std::int32_t a, std::int32_t b) {
      return _mm_castsi128_ps(_mm_insert_epi64(_mm_cvtsi64_si128(pair(a)), pair(b), 1));
    };
    const __m128 p01 = two(detail::Lo(q[0]), detail::Hi(q[0])), p23 = two(detail::Lo(q[1]), detail::Hi(q[1]));
    const __m128 p45 = two(detail::Lo(q[2]), detail::Hi(q[2])), p67 = two(detail::Lo(q[3]), detail::Hi(q[3]));
    const __m256 lo = _mm256_insertf128_ps(_mm256_castps128_ps256(p01), p45, 1);  // lanes 0 1 | 4 5
    const __m256 hi = _mm256_insertf128_ps(_mm256_castps128_ps256(p23), p67, 1);  // lanes 2 3 | 6 7
    const hn::Repartition<float, D> df;
    first = hn::BitCast(d, hn::Vec<decltype(df)>{_mm256_shuffle_ps(lo, hi, _MM_SHUFFLE(2, 0, 2, 0))});
    second = hn::BitCast(d, hn::Vec<decltype(df)>{_mm256_shuffle_ps(lo, hi, _MM_SHUFFLE(3, 1, 3, 1))});
    return;
  }
#endif
#if HWY_TARGET == HWY_AVX3
  if constexpr (detail::kEmulated<D>) if (::rgbdslam::simd::detail::gather_loads) {
    const auto pair = [&](std::int32_t i) { return detail::Load64(base + i); };
    const auto two = [&](std::int64_t q) {
      return _mm_castsi128_ps(_mm_insert_epi64(_mm_cvtsi64_si128(pair(detail::Lo(q))), pair(detail::Hi(q)), 1));
    };
    const __m512i ix = index.raw;
    __m512 lo = _mm512_setzero_ps(), hi = _mm512_setzero_ps();
    const __m128i quarters[4] = {_mm512_castsi512_si128(ix), _mm512_extracti32x4_epi32(ix, 1),
                                 _mm512_extracti32x4_epi32(ix, 2), _mm512_extracti32x4_epi32(ix, 3)};
    __m128 l[4], h[4];
    for (int k = 0; k < 4; ++k) {
      l[k] = two(_mm_cvtsi128_si64(quarters[k]));
      h[k] = two(_mm_extract_epi64(quarters[k], 1));
    }
    lo = _mm512_insertf32x4(_mm512_castps128_ps512(l[0]), l[1], 1);
    lo = _mm512_insertf32x4(lo, l[2], 2);
    lo = _mm512_insertf32x4(lo, l[3], 3);
    hi = _mm512_insertf32x4(_mm512_castps128_ps512(h[0]), h[1], 1);
    hi = _mm512_insertf32x4(hi, h[2], 2);
    hi = _mm512_insertf32x4(hi, h[3], 3);
    const hn::Repartition<float, D> df;
    first = hn::BitCast(d, hn::Vec<decltype(df)>{_mm512_shuffle_ps(lo, hi, _MM_SHUFFLE(2, 0, 2, 0))});
    second = hn::BitCast(d, hn::Vec<decltype(df)>{_mm512_shuffle_ps(lo, hi, _MM_SHUFFLE(3, 1, 3, 1))});
    return;
  }
#endif
  const hn::RebindToSigned<D> di;
  const hn::Repartition<std::int64_t, D> dl;
  const hn::Repartition<std::uint64_t, D> dq;
  const hn::Half<decltype(di)> dh;
  const auto bytes = hn::ShiftLeft<2>(index);  // the pair's byte offset: any multiple of 4
  const auto* pairs = reinterpret_cast<const std::uint64_t*>(base);
  const auto lo = hn::BitCast(d, hn::GatherOffset(dq, pairs, hn::PromoteTo(dl, hn::LowerHalf(dh, bytes))));
  const auto hi = hn::BitCast(d, hn::GatherOffset(dq, pairs, hn::PromoteTo(dl, hn::UpperHalf(dh, bytes))));
  first = hn::ConcatEven(d, hi, lo);  // little-endian: a pair's value at the lower address is its low half
  second = hn::ConcatOdd(d, hi, lo);
#endif
}

}  // namespace HWY_NAMESPACE
}  // namespace rgbdslam::simd_gather
HWY_AFTER_NAMESPACE();

#endif  // RGBDSLAM_CORE_GATHER_INL_H_
