#include "rgbdslam/io/frame_source.h"

#include <cmath>
#include <cstdint>

#include "rgbdslam/core/error.h"

namespace rgbdslam {

DepthImage quantiseDepth(const DepthImage& depth, const DepthEncoding& encoding) {
  if (!(encoding.scale > 0)) fail("depth scale {} must be positive", encoding.scale);
  DepthImage out(depth.width(), depth.height());
  const float to_metres = static_cast<float>(1.0 / encoding.scale);  // readDepth's arithmetic, bit for bit
  for (int v = 0; v < depth.height(); ++v) {
    const float* src = depth.row(v);
    float* dst = out.row(v);
    for (int u = 0; u < depth.width(); ++u) {
      const double value = std::round(static_cast<double>(src[u]) * encoding.scale);  // NaN fails both tests
      const std::uint16_t raw = value >= 1.0 && value <= 65535.0 ? static_cast<std::uint16_t>(value) : 0;
      dst[u] = encoding.isInvalid(raw) ? 0.0f : raw * to_metres;
    }
  }
  return out;
}

}  // namespace rgbdslam
