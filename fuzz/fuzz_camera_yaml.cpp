// camera.yaml: every accepted camera must pass validateSensor (finite, in range).
#include <cmath>

#include "fuzz_common.h"
#include "rgbdslam/io/dataset.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = rgbdslam::fuzz::writeInput(data, size, ".yaml");
  rgbdslam::fuzz::expectOnlyErrors([&] {
    const rgbdslam::SensorConfig s = rgbdslam::readCameraYaml(path);
    if (!std::isfinite(s.camera.fx) || !std::isfinite(s.camera.cx) || !(s.depth.scale > 0)) std::abort();
  });
  return 0;
}
