// Highway version of undistort_kernels.h. Compiled with -ffp-contract=off (src/core/CMakeLists.txt) and the
// scalar operation order, so the pixels come out bit-identical to the scalar kernel's.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "core/undistort_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include "core/gather-inl.h"

#include <algorithm>
#include <cstring>

#include "core/undistort_kernels.h"
#include "rgbdslam/core/simd.h"

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::undistort_kernels {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;
using simd_gather::HWY_NAMESPACE::Gather;
using simd_gather::HWY_NAMESPACE::GatherBytes;

const char* TargetName() { return hwy::TargetName(HWY_TARGET); }

// Lanes hold consecutive pixels of the row. A raw colour pixel is read as the 32-bit word at its first byte
// (r, g, b and the next pixel's r); the image's last pixel would end past the buffer, so it is read one byte
// early and shifted.
void ResampleRow(const Row& r) {
  static_assert(sizeof(Rgb8) == 3);
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  const hn::RebindToUnsigned<decltype(d)> du;
  const int N = int(hn::Lanes(d));
  const auto zero = hn::Zero(d), one = hn::Set(d, 1.0f), half = hn::Set(d, 0.5f);
  const auto none = hn::Set(di, -1), wi = hn::Set(di, r.width), hi = hn::Set(di, r.height);
  const auto wi_minus_1 = hn::Set(di, r.width - 1), hi_minus_1 = hn::Set(di, r.height - 1);
  const auto three = hn::Set(di, 3), row_bytes = hn::Set(di, 3 * r.width);
  const auto last = hn::Set(di, r.width * r.height - 1), below_right = hn::Set(di, r.width + 1);
  const auto byte = hn::Set(du, 0xFFu);
  const auto* colour_words = reinterpret_cast<const std::int32_t*>(r.colour);
  auto* colour_out = reinterpret_cast<std::uint8_t*>(r.colour_out);
  HWY_ALIGN std::uint32_t words[HWY_MAX_BYTES / 4];
  int u = 0;
  for (; u + N <= r.n; u += N) {
    const auto x = hn::LoadU(d, r.map_u + u), y = hn::LoadU(d, r.map_v + u);
    // The gathers' addresses are not a stream the hardware prefetcher follows, and the raw images come cold
    // from the reader thread: prefetch the map and both raw rows under the pixels kAhead to the right (in situ
    // on fr1 the stage fell from 1.2-1.9 to 0.7-1.3 ms).
    {
      constexpr int kAhead = 128;
      const int ahead = std::min(u + kAhead, r.n - 1);
      __builtin_prefetch(r.map_u + ahead);
      __builtin_prefetch(r.map_v + ahead);
      const int sx = std::clamp(int(r.map_u[u]) + kAhead, 0, r.width - 1);
      const std::size_t top = std::size_t(std::clamp(int(r.map_v[u]), 0, std::max(0, r.height - 2))) * r.width + sx;
      const std::size_t below = r.height > 1 ? top + r.width : top;  // the next raw row, where there is one
      if (r.depth) __builtin_prefetch(r.depth + top), __builtin_prefetch(r.depth + below);
      if (r.colour) __builtin_prefetch(r.colour + top), __builtin_prefetch(r.colour + below);
    }
    if (r.depth) {
      // Round half away from zero: x >= 0 ? int(x + 0.5) : -int(0.5 - x).
      const auto round = [&](auto c) {
        return hn::IfThenElse(hn::RebindMask(di, hn::Ge(c, zero)), hn::ConvertTo(di, hn::Add(c, half)),
                              hn::Sub(hn::Zero(di), hn::ConvertTo(di, hn::Sub(half, c))));
      };
      const auto su = round(x), sv = round(y);
      const auto inside = hn::And(hn::And(hn::Gt(su, none), hn::Gt(sv, none)), hn::And(hn::Lt(su, wi), hn::Lt(sv, hi)));
      const auto index = hn::IfThenElseZero(inside, hn::Add(hn::Mul(sv, wi), su));
      const auto depth = Gather(d, r.depth, index);
      hn::StoreU(hn::IfThenElseZero(hn::RebindMask(d, inside), depth), d, r.depth_out + u);
    }
    if (r.colour) {
      const auto fx0 = hn::Floor(x), fy0 = hn::Floor(y);
      const auto x0 = hn::ConvertTo(di, fx0), y0 = hn::ConvertTo(di, fy0);
      const auto inside = hn::And(hn::And(hn::Gt(x0, none), hn::Gt(y0, none)),
                                  hn::And(hn::Lt(x0, wi_minus_1), hn::Lt(y0, hi_minus_1)));
      const auto corner = hn::Add(hn::Mul(y0, wi), x0);
      const auto o00 = hn::Mul(corner, three), o01 = hn::Add(o00, row_bytes);
      const auto at_last = hn::And(inside, hn::Eq(hn::Add(corner, below_right), last));  // only the bottom-right can be
      const auto o11 = hn::Sub(hn::Add(o01, three), hn::IfThenElseZero(at_last, hn::Set(di, 1)));
      // Lanes outside a cell read the image's first word (every offset of theirs, not only the corner's, is
      // zeroed: a cell below the last row would read past the image).
      const auto gather = [&](auto offset) {
        return hn::BitCast(du, GatherBytes(di, colour_words, hn::IfThenElseZero(inside, offset)));
      };
      const auto w00 = gather(o00), w10 = gather(hn::Add(o00, three)), w01 = gather(o01);
      auto w11 = gather(o11);
      w11 = hn::IfThenElse(hn::RebindMask(du, at_last), hn::ShiftRight<8>(w11), w11);
      const auto ax = hn::Sub(x, fx0), ay = hn::Sub(y, fy0);
      const auto one_ax = hn::Sub(one, ax), one_ay = hn::Sub(one, ay);
      const auto channel = [&](auto w, auto shift) {
        return hn::ConvertTo(d, hn::BitCast(di, hn::And(hn::ShiftRight<decltype(shift)::value>(w), byte)));
      };
      const auto mix = [&](auto shift) {
        const auto top = hn::Add(hn::Mul(one_ax, channel(w00, shift)), hn::Mul(ax, channel(w10, shift)));
        const auto bottom = hn::Add(hn::Mul(one_ax, channel(w01, shift)), hn::Mul(ax, channel(w11, shift)));
        return hn::BitCast(du, hn::ConvertTo(di, hn::Add(hn::Add(hn::Mul(one_ay, top), hn::Mul(ay, bottom)), half)));
      };
      const auto red = mix(std::integral_constant<int, 0>{});
      const auto green = mix(std::integral_constant<int, 8>{});
      const auto blue = mix(std::integral_constant<int, 16>{});
      const auto rgb = hn::Or(hn::Or(red, hn::ShiftLeft<8>(green)), hn::ShiftLeft<16>(blue));
      hn::Store(hn::IfThenElseZero(hn::RebindMask(du, inside), rgb), du, words);
      // Three bytes per pixel: 4-byte stores whose fourth byte the next pixel overwrites, except the row's last.
      std::uint8_t* p = colour_out + 3 * std::size_t(u);
      const int whole = u + N < r.n ? N : N - 1;
      for (int k = 0; k < whole; ++k) std::memcpy(p + 3 * k, &words[k], 4);
      if (whole < N) std::memcpy(p + 3 * (N - 1), &words[N - 1], 3);
    }
  }
  resampleRowScalar(r, u);
}

}  // namespace HWY_NAMESPACE
}  // namespace rgbdslam::undistort_kernels
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace rgbdslam::undistort_kernels {
HWY_EXPORT(TargetName);
HWY_EXPORT(ResampleRow);

void resampleRow(const Row& r) {
  if (simd::scalar()) return resampleRowScalar(r);
  HWY_DYNAMIC_DISPATCH(ResampleRow)(r);
}

std::string target() { return simd::scalar() ? "scalar" : HWY_DYNAMIC_DISPATCH(TargetName)(); }

namespace {
const simd::KernelRegistration kUndistort("core.undistort", &target);
}  // namespace
}  // namespace rgbdslam::undistort_kernels
#endif  // HWY_ONCE
