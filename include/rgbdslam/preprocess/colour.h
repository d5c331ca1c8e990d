#pragma once
// Photometric preprocessing: normalised RGB (seed 000, Sect. 3.1 Eq. 2) and a grey image used as the
// guide of the guided image filter.
#include <Eigen/Core>

#include "rgbdslam/core/image.h"

namespace rgbdslam {

/// Seed 000 Eq. 2: m_p = (i_r, i_g, i_b) / (i_r + i_g + i_b), the chromaticity that removes intensity
/// changes due to illumination and viewing direction. Black (R = G = B = 0) has no chromaticity; it gets
/// (1/3, 1/3, 1/3), the value every grey shares, so the result always sums to 1 and is continuous along
/// the grey axis.
inline Eigen::Vector3f normalisedRgb(const Rgb8& c) {
  const int sum = int(c.r) + int(c.g) + int(c.b);
  if (sum == 0) return Eigen::Vector3f::Constant(1.0f / 3.0f);
  const float inv = 1.0f / float(sum);
  return {float(c.r) * inv, float(c.g) * inv, float(c.b) * inv};
}

/// Normalised RGB as three float planes (structure of arrays), r + g + b = 1 at every pixel.
struct NormalisedRgbImage {
  GreyImage r, g, b;
  int width() const { return r.width(); }
  int height() const { return r.height(); }
};

/// Eq. 2 for every pixel (parallel over rows).
NormalisedRgbImage normalisedRgbImage(const ColourImage& colour);

/// Luma in [0, 1] with the ITU-R BT.601 weights (0.299 R + 0.587 G + 0.114 B) / 255.
inline float greyValue(const Rgb8& c) { return (0.299f * c.r + 0.587f * c.g + 0.114f * c.b) * (1.0f / 255.0f); }
GreyImage greyImage(const ColourImage& colour);
/// The same into `grey`, reusing its buffer when it has the size already.
void greyImageInto(const ColourImage& colour, GreyImage& grey);
/// 3x3 box mean (the border rows and columns average the pixels inside the image).
GreyImage boxBlur3(const GreyImage& grey);
/// The same into `out` (not `grey` itself), reusing its buffer when it has the size already.
void boxBlur3Into(const GreyImage& grey, GreyImage& out);

}  // namespace rgbdslam
