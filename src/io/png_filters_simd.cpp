// Highway version of png_filters.h. Integer adds modulo 256, so the bytes are those of the scalar filter.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "io/png_filters_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include "io/png_filters.h"
#include "rgbdslam/core/simd.h"

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::png_filters {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

const char* TargetName() { return hwy::TargetName(HWY_TARGET); }

#if HWY_TARGET != HWY_SCALAR  // 16-byte vectors
template <int kBpp>
void SubRow(std::uint8_t* HWY_RESTRICT row, std::size_t n) {
  const hn::Full128<std::uint8_t> d;  // 16 bytes: 5 1/3 RGB pixels, 8 depth samples
  // Within a vector, lane j becomes the sum of lanes j, j - bpp, j - 2 bpp, ... (shifts by 1, 2, 4, 8 pixels);
  // then each lane adds the previous vector's last unfiltered byte of its channel, lane 16 - bpp + j % bpp,
  // which a byte shuffle repeats across the vector.
  HWY_ALIGN std::uint8_t pattern[16];
  for (int j = 0; j < 16; ++j) pattern[j] = std::uint8_t(16 - kBpp + j % kBpp);
  const auto carry_lanes = hn::Load(d, pattern);
  auto carry = hn::Zero(d);
  std::size_t i = 0;
  for (; i + 16 <= n; i += 16) {
    auto v = hn::LoadU(d, row + i);
    v = hn::Add(v, hn::ShiftLeftBytes<kBpp>(d, v));
    if constexpr (2 * kBpp < 16) v = hn::Add(v, hn::ShiftLeftBytes<2 * kBpp>(d, v));
    if constexpr (4 * kBpp < 16) v = hn::Add(v, hn::ShiftLeftBytes<4 * kBpp>(d, v));
    if constexpr (8 * kBpp < 16) v = hn::Add(v, hn::ShiftLeftBytes<8 * kBpp>(d, v));
    v = hn::Add(v, carry);
    hn::StoreU(v, d, row + i);
    carry = hn::TableLookupBytes(v, carry_lanes);
  }
  for (; i < n; ++i) row[i] = std::uint8_t(row[i] + (i >= kBpp ? row[i - kBpp] : 0));
}
#endif

void UnfilterSub(std::uint8_t* HWY_RESTRICT row, std::size_t n, std::size_t bpp) {
#if HWY_TARGET == HWY_SCALAR
  unfilterSubScalar(row, n, bpp);
#else
  switch (bpp) {
    case 1: return SubRow<1>(row, n);
    case 2: return SubRow<2>(row, n);
    case 3: return SubRow<3>(row, n);
    case 4: return SubRow<4>(row, n);
    default: return unfilterSubScalar(row, n, bpp);
  }
#endif
}

}  // namespace HWY_NAMESPACE
}  // namespace rgbdslam::png_filters
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace rgbdslam::png_filters {
HWY_EXPORT(TargetName);
HWY_EXPORT(UnfilterSub);

void unfilterSub(std::uint8_t* row, std::size_t n, std::size_t bpp) {
  if (simd::scalar()) return unfilterSubScalar(row, n, bpp);
  HWY_DYNAMIC_DISPATCH(UnfilterSub)(row, n, bpp);
}

std::string target() { return simd::scalar() ? "scalar" : HWY_DYNAMIC_DISPATCH(TargetName)(); }

namespace {
const simd::KernelRegistration kSub("io.png_unfilter", &target);
}  // namespace
}  // namespace rgbdslam::png_filters
#endif  // HWY_ONCE
