#include "rgbdslam/preprocess/colour.h"

#include <algorithm>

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
  GreyImage grey(colour.width(), colour.height());
  parallelFor(0, colour.height(), [&](int v) {
    const Rgb8* in = colour.row(v);
    float* out = grey.row(v);
    for (int u = 0; u < colour.width(); ++u) out[u] = greyValue(in[u]);
  });
  return grey;
}

GreyImage boxBlur3(const GreyImage& grey) {
  const int w = grey.width(), h = grey.height();
  GreyImage out(w, h);
  parallelFor(0, h, [&](int v) {
    const int y0 = std::max(0, v - 1), y1 = std::min(h - 1, v + 1);
    for (int u = 0; u < w; ++u) {
      const int x0 = std::max(0, u - 1), x1 = std::min(w - 1, u + 1);
      float sum = 0.0f;
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) sum += grey(x, y);
      out(u, v) = sum / float((y1 - y0 + 1) * (x1 - x0 + 1));
    }
  });
  return out;
}

}  // namespace rgbdslam
