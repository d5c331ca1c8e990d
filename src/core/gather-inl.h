// Gathers for the Highway kernels (included by each *_simd.cpp after <hwy/highway.h>, once per target: Highway's
// "-inl.h" pattern).
//
// A gather costs per element it loads: on this project's AMD EPYC (Zen 4) a 16-lane AVX-512 gather of 32-bit
// values took ~0.3 ns per element, an 8-lane AVX2 one ~0.4-0.56 ns, with each vector's lanes within 2 KiB of an
// L2-resident array (docs/mapping.md, Twelfth and Thirteenth rounds). Two things follow:
// - Where a kernel reads two adjacent values per lane (a voxel's two words, the x and y of a packed xyz point, the
//   left and right pixels of a bilinear cell), one 64-bit element per lane loads both: half the elements of two
//   32-bit gathers, for the same values (so the same results, bit for bit).
// - On AMD CPUs the AVX2 and AVX-512 targets gather by scalar loads inserted into the vector (Gather, GatherBytes,
//   and GatherAdjacent's 64-bit loads; simd::gathers(), RGBDSLAM_GATHER): on Zen 4, 0.43 against 0.56 ns per
//   element for 8 lanes and 0.41 against 0.53 for 16 (a throw-away benchmark of independent gathers within
//   12 KiB), and Zen 2 / Zen 3's (AVX2 only) gather instructions are slower still; on Intel cores the instruction
//   is about as fast as the loads or faster, so it stays there. The values, and so the results, are the same.
#if defined(RGBDSLAM_CORE_GATHER_INL_H_) == defined(HWY_TARGET_TOGGLE)
#ifdef RGBDSLAM_CORE_GATHER_INL_H_
#undef RGBDSLAM_CORE_GATHER_INL_H_
#else
#define RGBDSLAM_CORE_GATHER_INL_H_
#endif

#include <hwy/highway.h>

#include <cstdint>
#include <cstring>
#include <type_traits>

#include "rgbdslam/core/simd.h"

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::simd_gather {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

#if HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3
// The gathers by scalar loads, four lanes (128 bits) at a time; a full vector is split into and joined from its
// 128-bit quarters (two on AVX2, four on AVX-512).
namespace detail {
template <std::size_t kBytes, class T>
HWY_INLINE auto LoadBits(const T* HWY_RESTRICT p) {
  std::conditional_t<kBytes == 4, std::int32_t, std::int64_t> v;
  std::memcpy(&v, p, kBytes);
  return v;
}
HWY_INLINE std::int32_t Lo(std::int64_t q) { return std::int32_t(q); }
HWY_INLINE std::int32_t Hi(std::int64_t q) { return std::int32_t(q >> 32); }
/// The 32-bit values at byte offset kStep * offset[i] from base, i < 4.
template <int kStep, class T>
HWY_INLINE __m128i Loads4(const T* HWY_RESTRICT base, __m128i offset) {
  const auto* b = reinterpret_cast<const std::uint8_t*>(base);
  const std::int64_t q0 = _mm_cvtsi128_si64(offset), q1 = _mm_extract_epi64(offset, 1);
  const auto at = [&](std::int32_t i) { return LoadBits<4>(b + std::ptrdiff_t(i) * kStep); };
  __m128i x = _mm_cvtsi32_si128(at(Lo(q0)));
  x = _mm_insert_epi32(x, at(Hi(q0)), 1);
  x = _mm_insert_epi32(x, at(Lo(q1)), 2);
  return _mm_insert_epi32(x, at(Hi(q1)), 3);
}
/// base[index[i]] and base[index[i] + 1], i < 4, each pair as one 64-bit load.
template <class T>
HWY_INLINE void Pairs4(const T* HWY_RESTRICT base, __m128i index, __m128& first, __m128& second) {
  const auto two = [&](std::int64_t q) {
    return _mm_castsi128_ps(_mm_insert_epi64(_mm_cvtsi64_si128(LoadBits<8>(base + Lo(q))), LoadBits<8>(base + Hi(q)), 1));
  };
  const __m128 p01 = two(_mm_cvtsi128_si64(index)), p23 = two(_mm_extract_epi64(index, 1));  // f0 s0 f1 s1 | f2 s2 f3 s3
  first = _mm_shuffle_ps(p01, p23, _MM_SHUFFLE(2, 0, 2, 0));
  second = _mm_shuffle_ps(p01, p23, _MM_SHUFFLE(3, 1, 3, 1));
}
#if HWY_TARGET == HWY_AVX2
constexpr int kQuarters = 2;
using RawI = __m256i;
using RawF = __m256;
HWY_INLINE __m128i Quarter(__m256i v, int k) { return k == 0 ? _mm256_castsi256_si128(v) : _mm256_extracti128_si256(v, 1); }
HWY_INLINE __m256i Join(const __m128i* q) { return _mm256_inserti128_si256(_mm256_castsi128_si256(q[0]), q[1], 1); }
HWY_INLINE __m256 Join(const __m128* q) { return _mm256_insertf128_ps(_mm256_castps128_ps256(q[0]), q[1], 1); }
#else
constexpr int kQuarters = 4;
using RawI = __m512i;
using RawF = __m512;
HWY_INLINE __m128i Quarter(__m512i v, int k) {
  switch (k) {
    case 0: return _mm512_castsi512_si128(v);
    case 1: return _mm512_extracti32x4_epi32(v, 1);
    case 2: return _mm512_extracti32x4_epi32(v, 2);
    default: return _mm512_extracti32x4_epi32(v, 3);
  }
}
HWY_INLINE __m512i Join(const __m128i* q) {
  __m512i r = _mm512_castsi128_si512(q[0]);
  r = _mm512_inserti32x4(r, q[1], 1);
  r = _mm512_inserti32x4(r, q[2], 2);
  return _mm512_inserti32x4(r, q[3], 3);
}
HWY_INLINE __m512 Join(const __m128* q) {
  __m512 r = _mm512_castps128_ps512(q[0]);
  r = _mm512_insertf32x4(r, q[1], 1);
  r = _mm512_insertf32x4(r, q[2], 2);
  return _mm512_insertf32x4(r, q[3], 3);
}
#endif
template <int kStep, class T>
HWY_INLINE RawI Loads(const T* HWY_RESTRICT base, RawI offset) {
  __m128i q[kQuarters];
  for (int k = 0; k < kQuarters; ++k) q[k] = Loads4<kStep>(base, Quarter(offset, k));
  return Join(q);
}
/// Whether the loads are asked for (simd::gathers(); default: on AMD CPUs).
HWY_INLINE bool ByLoads() { return ::rgbdslam::simd::detail::gather_loads; }
/// A full vector of 32-bit lanes (what the loads fill).
template <class D>
constexpr bool kFull32 = sizeof(hn::TFromD<D>) == 4 && hn::MaxLanes(D()) == HWY_LANES(std::int32_t);
}  // namespace detail
#endif

/// The 32-bit values at byte offset kStep * offset[i] from base: with kStep the element size hn::GatherIndex,
/// with 1 hn::GatherOffset, or scalar loads (see the top).
template <int kStep, class D>
HWY_INLINE hn::Vec<D> GatherStep(D d, const hn::TFromD<D>* HWY_RESTRICT base, hn::Vec<hn::RebindToSigned<D>> offset) {
  static_assert(kStep == 1 || kStep == int(sizeof(hn::TFromD<D>)), "element indices or byte offsets");
#if HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3
  if constexpr (detail::kFull32<D>) {
    if (detail::ByLoads()) {
      const hn::RebindToSigned<D> di;
      return hn::BitCast(d, hn::Vec<decltype(di)>{detail::Loads<kStep>(base, offset.raw)});
    }
  }
#endif
  if constexpr (kStep == 1) return hn::GatherOffset(d, base, offset);
  else return hn::GatherIndex(d, base, offset);
}

/// base[index] for each lane (32-bit lanes).
template <class D>
HWY_INLINE hn::Vec<D> Gather(D d, const hn::TFromD<D>* HWY_RESTRICT base, hn::Vec<hn::RebindToSigned<D>> index) {
  return GatherStep<int(sizeof(hn::TFromD<D>))>(d, base, index);
}

/// The 32-bit value at byte offset offset[i] from base, for each lane.
template <class D>
HWY_INLINE hn::Vec<D> GatherBytes(D d, const hn::TFromD<D>* HWY_RESTRICT base, hn::Vec<hn::RebindToSigned<D>> offset) {
  return GatherStep<1>(d, base, offset);
}

/// first = base[index], second = base[index + 1] for each lane (32-bit lanes; `base` needs only its own alignment).
template <class D>
HWY_INLINE void GatherAdjacent(D d, const hn::TFromD<D>* HWY_RESTRICT base, hn::Vec<hn::RebindToSigned<D>> index,
                               hn::Vec<D>& first, hn::Vec<D>& second) {
  static_assert(sizeof(hn::TFromD<D>) == 4, "32-bit lanes");
#if HWY_TARGET == HWY_SCALAR
  first = hn::GatherIndex(d, base, index), second = hn::GatherIndex(d, base + 1, index);
#else
#if HWY_TARGET == HWY_AVX2 || HWY_TARGET == HWY_AVX3
  if constexpr (detail::kFull32<D>) {
    if (detail::ByLoads()) {
      __m128 f[detail::kQuarters], s[detail::kQuarters];
      for (int k = 0; k < detail::kQuarters; ++k) detail::Pairs4(base, detail::Quarter(index.raw, k), f[k], s[k]);
      const hn::Repartition<float, D> df;
      first = hn::BitCast(d, hn::Vec<decltype(df)>{detail::Join(f)});
      second = hn::BitCast(d, hn::Vec<decltype(df)>{detail::Join(s)});
      return;
    }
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
