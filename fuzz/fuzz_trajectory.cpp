// TUM trajectories: every accepted pose is finite.
#include "fuzz_common.h"
#include "rgbdslam/io/trajectory.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = rgbdslam::fuzz::writeInput(data, size, ".txt");
  rgbdslam::fuzz::expectOnlyErrors([&] {
    for (const auto& p : rgbdslam::readTumTrajectory(path))
      if (!p.T_world_cam.matrix().allFinite()) std::abort();
  });
  return 0;
}
