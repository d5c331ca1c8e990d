// Images as the dataset loader reads them (16-bit depth PNG, 8-bit colour PNG/JPEG; seeds of each kind in
// fuzz/corpus/image, so that the fast paths, png_inflate.h and jpeg_turbo.h, are reached as well as OpenCV).
#include "fuzz_common.h"
#include "rgbdslam/io/image_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = rgbdslam::fuzz::writeInput(data, size, ".png");
  rgbdslam::fuzz::expectOnlyErrors([&] { (void)rgbdslam::readDepth(path, rgbdslam::DepthEncoding{}); });
  rgbdslam::fuzz::expectOnlyErrors([&] { (void)rgbdslam::readColour(path); });
  return 0;
}
