// TUM list files (rgb.txt / depth.txt) and the camera detection from their headers.
#include "fuzz_common.h"
#include "rgbdslam/io/dataset.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = rgbdslam::fuzz::writeInput(data, size, ".txt");
  rgbdslam::fuzz::expectOnlyErrors([&] { (void)rgbdslam::readListFile(path); });
  rgbdslam::fuzz::expectOnlyErrors([&] { (void)rgbdslam::detectTumCamera(path); });
  return 0;
}
