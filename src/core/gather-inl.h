// Gathers of two neighbouring 32-bit values per lane, for the Highway kernels (included by each *_simd.cpp after
// <hwy/highway.h>, once per target: Highway's "-inl.h" pattern).
//
// A gather costs per element it loads: on this project's AMD EPYC (Zen 4) a 16-lane AVX-512 gather of 32-bit
// values took ~0.3 ns per element, an 8-lane AVX2 one ~0.4 ns, with each vector's lanes within 2 KiB of an L2-resident
// array (docs/mapping.md, Twelfth round). Where a kernel reads two adjacent values per lane (a voxel's two words, the x
// and y of a packed xyz point, the left and right pixels of a bilinear cell), one 64-bit element per lane loads
// both: half the elements of two 32-bit gathers, for the same values (so the same results, bit for bit).
#if defined(RGBDSLAM_CORE_GATHER_INL_H_) == defined(HWY_TARGET_TOGGLE)
#ifdef RGBDSLAM_CORE_GATHER_INL_H_
#undef RGBDSLAM_CORE_GATHER_INL_H_
#else
#define RGBDSLAM_CORE_GATHER_INL_H_
#endif

#include <hwy/highway.h>

#include <cstdint>

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::simd_gather {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

/// first = base[index], second = base[index + 1] for each lane (32-bit lanes; `base` needs only its own alignment).
template <class D>
HWY_INLINE void GatherAdjacent(D d, const hn::TFromD<D>* HWY_RESTRICT base, hn::Vec<hn::RebindToSigned<D>> index,
                               hn::Vec<D>& first, hn::Vec<D>& second) {
  static_assert(sizeof(hn::TFromD<D>) == 4, "32-bit lanes");
#if HWY_TARGET == HWY_SCALAR
  first = hn::GatherIndex(d, base, index), second = hn::GatherIndex(d, base + 1, index);
#else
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
