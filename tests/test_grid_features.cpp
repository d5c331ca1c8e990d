// Depth contours and the Chebyshev distance map of the hypothesis-grid odometry (seed 001 Sect. 3.2-3.3).
#include <gtest/gtest.h>

#include <random>

#include "rgbdslam/odometry/depth_contours.h"
#include "rgbdslam/odometry/distance_map.h"

using namespace rgbdslam;

namespace {

Image<std::uint8_t> randomFeatures(int w, int h, double density, unsigned seed) {
  std::mt19937 rng(seed);
  std::bernoulli_distribution on(density);
  Image<std::uint8_t> f(w, h, 0);
  for (std::size_t i = 0; i < f.size(); ++i) f[i] = on(rng) ? 1 : 0;
  return f;
}

void expectSameAsBruteForce(const Image<std::uint8_t>& features, const DistanceMapOptions& options) {
  const DistanceMap fast = computeDistanceMap(features, options);
  const DistanceMap slow = computeDistanceMapBruteForce(features);
  ASSERT_EQ(fast.distance.size(), slow.distance.size());
  const int W = features.width();
  int mismatches = 0;
  for (std::size_t i = 0; i < fast.distance.size() && mismatches < 5; ++i) {
    if (fast.distance[i] != slow.distance[i]) {
      ++mismatches;
      ADD_FAILURE() << "pixel " << i % W << "," << i / W << ": " << fast.distance[i] << " vs " << slow.distance[i];
      continue;
    }
    if (slow.nearest[i] == DistanceMap::kNone) {
      EXPECT_EQ(fast.nearest[i], DistanceMap::kNone);
      continue;
    }
    // Ties are legal: the stored feature must be a feature at exactly the brute-force distance.
    const int n = fast.nearest[i];
    ASSERT_GE(n, 0);
    EXPECT_TRUE(features[std::size_t(n)]);
    const int d = std::max(std::abs(n % W - int(i % W)), std::abs(n / W - int(i / W)));
    EXPECT_EQ(d, slow.distance[i]) << "pixel " << i;
  }
}

}  // namespace

TEST(DistanceMap, MatchesBruteForceForEveryTilingAndDensity) {
  for (const double density : {0.0005, 0.01, 0.2}) {
    const auto features = randomFeatures(203, 151, density, unsigned(density * 1e4));
    for (const auto& [rows, cols] : std::vector<std::pair<int, int>>{{1, 1}, {7, 13}, {64, 128}, {500, 500}})
      expectSameAsBruteForce(features, {rows, cols, true});
    expectSameAsBruteForce(features, {64, 128, false});
  }
}

TEST(DistanceMap, VgaContourImageMatchesBruteForce) {
  Image<std::uint8_t> f(640, 480, 0);
  for (int u = 50; u < 600; ++u) f(u, 100 + u / 7) = 1;  // a slanted line
  for (int v = 20; v < 460; ++v) f(320 + int(40 * std::sin(v * 0.05)), v) = 1;  // a wiggle
  f(639, 0) = f(0, 479) = 1;  // corners, so the skewed tiles' clipping is exercised
  expectSameAsBruteForce(f, {});
}

TEST(DistanceMap, EmptyAndFullImages) {
  const DistanceMap none = computeDistanceMap(Image<std::uint8_t>(40, 30, 0));
  for (std::size_t i = 0; i < none.distance.size(); ++i) {
    EXPECT_EQ(none.distance[i], DistanceMap::kFar);
    EXPECT_EQ(none.nearest[i], DistanceMap::kNone);
  }
  const DistanceMap all = computeDistanceMap(Image<std::uint8_t>(40, 30, 1), {4, 4, true});
  for (std::size_t i = 0; i < all.distance.size(); ++i) EXPECT_EQ(all.distance[i], 0);
}

TEST(DepthContours, SyntheticDepthStepGivesTheNearSideOutline) {
  // A 60 x 60 pixel box at 1 m in front of a wall at 2 m, with a sensor shadow (invalid) to its right.
  PinholeCamera camera;
  camera.width = 160, camera.height = 120, camera.fx = camera.fy = 100, camera.cx = 79.5, camera.cy = 59.5;
  DepthImage depth(160, 120, 2.0f);
  for (int v = 30; v < 90; ++v)
    for (int u = 40; u < 100; ++u) depth(u, v) = 1.0f;
  for (int v = 30; v < 90; ++v)
    for (int u = 100; u < 106; ++u) depth(u, v) = 0.0f;
  const Image<float> g = depthGradientNorm(depth);
  EXPECT_FLOAT_EQ(g(20, 20), 0.0f);  // flat wall
  EXPECT_GT(g(40, 60), 0.1f);        // across the step

  ContourOptions options;
  options.sample_spacing = 1;
  options.max_samples = 0;
  const DepthContours c = extractDepthContours(depth, camera, options);
  ASSERT_FALSE(c.contours.empty());
  int edge_pixels = 0;
  for (int v = 0; v < 120; ++v)
    for (int u = 0; u < 160; ++u) {
      if (!c.edges(u, v)) continue;
      ++edge_pixels;
      EXPECT_FLOAT_EQ(depth(u, v), 1.0f) << "edge on the far side at " << u << "," << v;
      const bool on_outline = u == 40 || u == 99 || v == 30 || v == 89;
      EXPECT_TRUE(on_outline) << u << "," << v;
    }
  // The box outline, the shadow side included: 4 x 60 - 4 pixels, 4 x 0.6 m in 3-D (pixel pitch 1 cm at 1 m).
  EXPECT_GE(edge_pixels, 220);
  EXPECT_LE(edge_pixels, 236);
  EXPECT_NEAR(c.totalArcLength(), 2.36, 0.12);
  double weights = 0;
  for (const auto& contour : c.contours)
    for (const auto& s : contour.samples) {
      weights += s.weight;
      EXPECT_NEAR(s.point.z(), 1.0f, 1e-6f);
      EXPECT_NEAR(s.point.x(), (s.u - 79.5) / 100.0, 1e-5);
    }
  EXPECT_NEAR(weights, c.totalArcLength(), 1e-4);
}

TEST(DepthContours, SubsamplingCapsTheSampleCountAndKeepsTheArcLength) {
  PinholeCamera camera;
  camera.width = 160, camera.height = 120, camera.fx = camera.fy = 100, camera.cx = 79.5, camera.cy = 59.5;
  DepthImage depth(160, 120, 2.0f);
  for (int v = 30; v < 90; ++v)
    for (int u = 40; u < 100; ++u) depth(u, v) = 1.0f;
  ContourOptions options;
  options.max_samples = 40;
  const DepthContours c = extractDepthContours(depth, camera, options);
  EXPECT_LE(c.sampleCount(), 40u + 2 * c.contours.size());
  double weights = 0;
  for (const auto& contour : c.contours)
    for (const auto& s : contour.samples) weights += s.weight;
  EXPECT_NEAR(weights, c.totalArcLength(), 1e-4);
}
