#pragma once
// A test-only Highway entry point for core/gather-inl.h's gathers (tests/gather_lanes_simd.cpp): each helper
// applied to whole vectors of lanes on the target the dispatcher picks now.
#include <cstdint>
#include <string>

namespace rgbdslam::test {

struct GatherLanesInput {
  const float* base = nullptr;          ///< Gather / GatherAdjacent: base[index[i]] (and base[index[i] + 1])
  const std::int32_t* index = nullptr;  ///< n indices (may be negative: base need not be the array's start)
  const std::int32_t* bytes = nullptr;  ///< GatherBytes: the 32-bit value at byte offset offset[i] from bytes
  const std::int32_t* offset = nullptr;
  int n = 0;  ///< a multiple of 16
};
struct GatherLanesOutput {
  float* gather = nullptr;
  float* first = nullptr;
  float* second = nullptr;
  std::int32_t* bytes = nullptr;
};

void gatherLanes(const GatherLanesInput& in, const GatherLanesOutput& out);
/// The Highway target gatherLanes runs on now ("AVX2", "AVX3", ...).
std::string gatherLanesTarget();

}  // namespace rgbdslam::test
