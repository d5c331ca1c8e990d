// Highway entry point of tests/gather_lanes.h: core/gather-inl.h's helpers over whole vectors.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "gather_lanes_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include "core/gather-inl.h"
#include "gather_lanes.h"

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::test {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

const char* Target() { return hwy::TargetName(HWY_TARGET); }

void GatherLanes(const GatherLanesInput& in, const GatherLanesOutput& out) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  const int N = int(hn::Lanes(d));
  for (int i = 0; i + N <= in.n; i += N) {
    const auto index = hn::LoadU(di, in.index + i);
    hn::StoreU(simd_gather::HWY_NAMESPACE::Gather(d, in.base, index), d, out.gather + i);
    hn::Vec<decltype(d)> first, second;
    simd_gather::HWY_NAMESPACE::GatherAdjacent(d, in.base, index, first, second);
    hn::StoreU(first, d, out.first + i);
    hn::StoreU(second, d, out.second + i);
    hn::StoreU(simd_gather::HWY_NAMESPACE::GatherBytes(di, in.bytes, hn::LoadU(di, in.offset + i)), di, out.bytes + i);
  }
}

}  // namespace HWY_NAMESPACE
}  // namespace rgbdslam::test
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace rgbdslam::test {
HWY_EXPORT(Target);
HWY_EXPORT(GatherLanes);
void gatherLanes(const GatherLanesInput& in, const GatherLanesOutput& out) { HWY_DYNAMIC_DISPATCH(GatherLanes)(in, out); }
std::string gatherLanesTarget() { return HWY_DYNAMIC_DISPATCH(Target)(); }
}  // namespace rgbdslam::test
#endif
