// g2o pose graphs (VERTEX_SE3:QUAT / EDGE_SE3:QUAT).
#include "fuzz_common.h"
#include "rgbdslam/backend/pose_graph.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string path = rgbdslam::fuzz::writeInput(data, size, ".g2o");
  rgbdslam::fuzz::expectOnlyErrors([&] { (void)rgbdslam::readG2o(path); });
  return 0;
}
