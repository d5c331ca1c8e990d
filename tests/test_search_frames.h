#pragma once
// Test and benchmark data for the nearest-neighbour search: random points, and landmarks back-projected from
// two consecutive real frames, in 3-D (geometry) and 6-D (geometry + normalised colour weighted by alpha,
// seed 000 Eq. 4: sqrt(1 - alpha) p and sqrt(alpha) rgb/(r+g+b), so the Euclidean norm is Eq. 4's metric).
#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "rgbdslam/io/dataset.h"

namespace rgbdslam::test {

template <int D>
using SearchPoints = std::vector<Eigen::Matrix<float, D, 1>>;

/// n points uniform in [0, 1)^D.
template <int D>
SearchPoints<D> randomPoints(int n, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  SearchPoints<D> points(n);
  for (auto& p : points)
    for (int d = 0; d < D; ++d) p[d] = u(rng);
  return points;
}

/// Up to `count` landmarks of frame `index`: valid pixels picked at random (seeded), back-projected with the
/// ideal pinhole model; D = 3 keeps geometry, D = 6 appends the weighted normalised colour.
template <int D>
SearchPoints<D> frameLandmarks(const TumDataset& dataset, std::size_t index, int count, float alpha,
                               std::uint32_t seed) {
  static_assert(D == 3 || D == 6);
  const RgbdFrame frame = dataset.load(index);
  const PinholeCamera& camera = dataset.sensor().camera;
  std::vector<int> valid;
  for (int v = 0; v < frame.depth.height(); ++v)
    for (int u = 0; u < frame.depth.width(); ++u)
      if (frame.depth(u, v) > 0.0f) valid.push_back(v * frame.depth.width() + u);
  std::mt19937 rng(seed);
  std::shuffle(valid.begin(), valid.end(), rng);
  valid.resize(std::min<std::size_t>(valid.size(), count));
  const float geometry_weight = std::sqrt(1.0f - alpha), colour_weight = std::sqrt(alpha);
  SearchPoints<D> points;
  for (int pixel : valid) {
    const int u = pixel % frame.depth.width(), v = pixel / frame.depth.width();
    const Eigen::Vector3f p = camera.backproject(u, v, frame.depth(u, v)).template cast<float>();
    Eigen::Matrix<float, D, 1> x;
    x.template head<3>() = (D == 3 ? 1.0f : geometry_weight) * p;
    if constexpr (D == 6) {
      const Rgb8 c = frame.colour(u, v);
      const float sum = std::max(1.0f, float(c.r) + float(c.g) + float(c.b));
      x.template tail<3>() = colour_weight * Eigen::Vector3f(c.r / sum, c.g / sum, c.b / sum);
    }
    points.push_back(x);
  }
  return points;
}

}  // namespace rgbdslam::test
