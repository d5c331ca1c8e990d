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

namespace rgbdslam {

std::optional<RgbdFrame> FrameSource::next() {
  if (next_index_ >= size()) return std::nullopt;
  const std::size_t i = next_index_++;  // advance first: after a throw the next call moves on
  return load(i);
}

std::optional<std::size_t> FrameSource::knownSize() const {
  if (!randomAccess()) return std::nullopt;
  return size();
}

std::size_t FrameSource::size() const {
  fail("{}: a streaming source (live sensor) has no frame count; read it with next()", name());
}

RgbdFrame FrameSource::load(std::size_t i) const {
  fail("{}: a streaming source (live sensor) has no random access (frame {} asked); read it with next()", name(), i);
}

}  // namespace rgbdslam
