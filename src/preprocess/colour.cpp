#include "rgbdslam/preprocess/colour.h"

#include <algorithm>
#include <vector>

#include "preprocess/preprocess_kernels.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"

namespace rgbdslam {

NormalisedRgbImage normalisedRgbImage(const ColourImage& colour) {
  const int w = colour.width(), h = colour.height();
  NormalisedRgbImage out{GreyImage(w, h), GreyImage(w, h), GreyImage(w, h)};
  parallelFor(0, h, [&](int v) {
    const Rgb8* in = colour.row(v);
    float *r = out.r.row(v), *g = out.g.row(v), *b = out.b.row(v);
    for (int u = 0; u < w; ++u) {
      const Eigen::Vector3f n = normalisedRgb(in[u]);
      r[u] = n.x(), g[u] = n.y(), b[u] = n.z();
    }
  });
  return out;
}

GreyImage greyImage(const ColourImage& colour) {
  GreyImage grey;
  greyImageInto(colour, grey);
  return grey;
}

void greyImageInto(const ColourImage& colour, GreyImage& grey) {
  grey.ensureSize(colour.width(), colour.height());
  parallelFor(0, colour.height(), [&](int v) {
    static_assert(sizeof(Rgb8) == 3, "packed RGB");
    // greyValue per pixel, vectorised (preprocess_kernels::greyRow, bit-identical).
    preprocess_kernels::greyRow(reinterpret_cast<const std::uint8_t*>(colour.row(v)), colour.width(), grey.row(v));
  });
}

GreyImage boxBlur3(const GreyImage& grey) {
  GreyImage out;
  boxBlur3Into(grey, out);
  return out;
}

void boxBlur3Into(const GreyImage& grey, GreyImage& out) {
  if (&grey == &out) fail("boxBlur3Into: the output must not be the input");
  const int w = grey.width(), h = grey.height();
  out.ensureSize(w, h);
  if (w == 0 || h == 0) return;
  // Separable: a vertical 3-sum per column, then a horizontal 3-sum, divided by the window's pixel count.
  parallelFor(0, h, [&](int v) {
    const int y0 = std::max(0, v - 1), y1 = std::min(h - 1, v + 1);
    const float rows = float(y1 - y0 + 1);
    static thread_local std::vector<float> column;
    column.assign(std::size_t(w), 0.0f);
    for (int y = y0; y <= y1; ++y) {
      const float* in = grey.row(y);
      for (int u = 0; u < w; ++u) column[u] += in[u];
    }
    float* o = out.row(v);
    if (w == 1) {
      o[0] = column[0] / rows;
      return;
    }
    o[0] = (column[0] + column[1]) / (2.0f * rows);
    const float inv = 1.0f / (3.0f * rows);
    for (int u = 1; u + 1 < w; ++u) o[u] = (column[u - 1] + column[u] + column[u + 1]) * inv;
    o[w - 1] = (column[w - 2] + column[w - 1]) / (2.0f * rows);
  });
}

}  // namespace rgbdslam
