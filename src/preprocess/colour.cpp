#include "rgbdslam/preprocess/colour.h"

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

}  // namespace rgbdslam
