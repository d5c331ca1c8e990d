// PLY (binary little-endian point clouds and meshes).
#include "fuzz_common.h"
#include "rgbdslam/io/ply.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = rgbdslam::fuzz::writeInput(data, size, ".ply");
  rgbdslam::fuzz::expectOnlyErrors([&] { (void)rgbdslam::readPlyPoints(path); });
  rgbdslam::fuzz::expectOnlyErrors([&] { (void)rgbdslam::readPlyMesh(path); });
  return 0;
}
