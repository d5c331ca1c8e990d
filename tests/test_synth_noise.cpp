// The Kinect noise model: Nguyen et al.'s axial sigma, disparity quantisation, dropouts, determinism.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <set>

#include "rgbdslam/core/error.h"
#include "rgbdslam/synth/kinect_noise.h"

namespace rgbdslam::synth {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct Stats {
  double mean = 0, std = 0;
  std::size_t valid = 0;
};

/// Noise applied to a fronto-parallel wall at depth z (cos incidence = 1).
DepthImage noisyWall(double z, std::uint64_t seed = 1, int frame = 0, double cos_incidence = 1.0) {
  DepthImage depth(640, 480, static_cast<float>(z));
  const Image<float> cosine(640, 480, static_cast<float>(cos_incidence));
  ColourImage no_colour;
  applyKinectNoise(depth, cosine, no_colour, seed, frame);
  return depth;
}

Stats errorStats(const DepthImage& noisy, double z) {
  Stats s;
  double sum = 0, sum2 = 0;
  for (std::size_t i = 0; i < noisy.size(); ++i)
    if (validDepth(noisy[i])) {
      const double e = noisy[i] - z;
      sum += e, sum2 += e * e, ++s.valid;
    }
  s.mean = sum / s.valid;
  s.std = std::sqrt(sum2 / s.valid - s.mean * s.mean);
  return s;
}

TEST(KinectNoise, AxialSigmaFollowsNguyen2012) {
  EXPECT_NEAR(kinectAxialSigma(0.4, 0), 0.0012, 1e-12);
  EXPECT_NEAR(kinectAxialSigma(1.0, 0), 0.0012 + 0.0019 * 0.36, 1e-12);
  EXPECT_NEAR(kinectAxialSigma(3.0, 0), 0.0012 + 0.0019 * 6.76, 1e-12);
  // The angular term only above 10 degrees, growing towards grazing.
  EXPECT_EQ(kinectAxialSigma(2.0, 0.1), kinectAxialSigma(2.0, 0));
  const double theta = 60 * kPi / 180;
  EXPECT_NEAR(kinectAxialSigma(2.0, theta),
              kinectAxialSigma(2.0, 0) + 0.0001 / std::sqrt(2.0) * theta * theta / std::pow(kPi / 2 - theta, 2), 1e-12);
  EXPECT_GT(kinectAxialSigma(2.0, 75 * kPi / 180), kinectAxialSigma(2.0, theta));
}

TEST(KinectNoise, QuantisationStepGrowsWithTheSquareOfDepth) {
  const double fb = 525.0 * 0.075;
  EXPECT_NEAR(kinectQuantisationStep(1.0), 1.0 / (8 * fb), 1e-12);
  EXPECT_NEAR(kinectQuantisationStep(3.0) / kinectQuantisationStep(1.0), 9.0, 1e-9);
  // Quantised depths are exactly f b / (n / 8) for an integer n.
  for (const double z : {0.55, 1.0, 1.7, 2.9, 4.3}) {
    const double q = kinectQuantiseDepth(z);
    const double eighths = 8 * fb / q;
    EXPECT_NEAR(eighths, std::round(eighths), 1e-9) << z;
    EXPECT_LE(std::abs(q - z), 0.51 * kinectQuantisationStep(z) * 1.01) << z;
  }
}

TEST(KinectNoise, DepthErrorGrowsWithDistanceAsStated) {
  const Stats near = errorStats(noisyWall(1.0), 1.0), far = errorStats(noisyWall(3.0), 3.0);
  // Gaussian sigma and the uniform quantisation error (step^2 / 12) add in variance.
  auto expected = [](double z) {
    const double sigma = kinectAxialSigma(z, 0), step = kinectQuantisationStep(z);
    return std::sqrt(sigma * sigma + step * step / 12);
  };
  EXPECT_NEAR(near.std, expected(1.0), 0.15 * expected(1.0));
  EXPECT_NEAR(far.std, expected(3.0), 0.15 * expected(3.0));
  EXPECT_GT(far.std / near.std, 5.0);
  EXPECT_LT(std::abs(near.mean), 0.1 * near.std);
  EXPECT_LT(std::abs(far.mean), 0.1 * far.std);
  EXPECT_GT(near.valid, 0.99 * 640 * 480);  // only speckles lost on a clean wall
}

TEST(KinectNoise, NoisyDepthsLieOnTheDisparityLattice) {
  const DepthImage noisy = noisyWall(1.0);
  const double fb = 525.0 * 0.075;
  std::set<float> levels;
  for (std::size_t i = 0; i < noisy.size(); ++i)
    if (validDepth(noisy[i])) {
      const double eighths = 8 * fb / noisy[i];
      ASSERT_NEAR(eighths, std::round(eighths), 1e-3);
      levels.insert(noisy[i]);
    }
  ASSERT_GE(levels.size(), 3u);
  EXPECT_LT(levels.size(), 20u);
  // Adjacent levels near 1 m are one quantisation step (~3.2 mm) apart.
  std::vector<float> sorted(levels.begin(), levels.end());
  for (std::size_t i = 1; i < sorted.size(); ++i) {
    const double mid = 0.5 * (sorted[i] + sorted[i - 1]);
    EXPECT_NEAR(sorted[i] - sorted[i - 1], kinectQuantisationStep(mid), 0.05 * kinectQuantisationStep(mid));
  }
}

TEST(KinectNoise, RangeLimitsAndGrazingAnglesDropDepth) {
  for (const double z : {0.3, 5.5}) EXPECT_EQ(errorStats(noisyWall(z), z).valid, 0u) << z;
  EXPECT_EQ(errorStats(noisyWall(2.0, 1, 0, std::cos(85 * kPi / 180)), 2.0).valid, 0u);
  EXPECT_GT(errorStats(noisyWall(2.0, 1, 0, std::cos(60 * kPi / 180)), 2.0).valid, 0.99 * 640 * 480);
  // Halfway through the 70-80 degree ramp about half survive.
  const double half = errorStats(noisyWall(2.0, 1, 0, std::cos(75 * kPi / 180)), 2.0).valid / (640.0 * 480.0);
  EXPECT_NEAR(half, 0.5, 0.05);
}

TEST(KinectNoise, EdgesAndProjectorShadowsAreDropped) {
  // Background at 2 m on the left, foreground at 1 m from column 320 on.
  DepthImage depth(640, 480, 2.0f);
  for (int v = 0; v < 480; ++v)
    for (int u = 320; u < 640; ++u) depth(u, v) = 1.0f;
  const Image<float> cosine(640, 480, 1.0f);
  ColourImage no_colour;
  applyKinectNoise(depth, cosine, no_colour, 3, 0);
  auto validInColumn = [&](int u) {
    int n = 0;
    for (int v = 0; v < 480; ++v) n += validDepth(depth(u, v));
    return n / 480.0;
  };
  // The projector, 7.5 cm to the right, cannot light the background within f b (1/1 - 1/2) ~ 19.7 px left
  // of the foreground's edge.
  for (int u = 301; u < 320; ++u) EXPECT_EQ(validInColumn(u), 0.0) << u;
  EXPECT_GT(validInColumn(290), 0.98);
  EXPECT_LT(validInColumn(320), 0.35);  // the foreground's edge column: 80 % dropout
  EXPECT_GT(validInColumn(330), 0.98);
}

TEST(KinectNoise, DeterministicPerSeedAndFrame) {
  auto same = [](const DepthImage& a, const DepthImage& b) {
    return std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
  };
  EXPECT_TRUE(same(noisyWall(1.5, 4, 2), noisyWall(1.5, 4, 2)));
  EXPECT_FALSE(same(noisyWall(1.5, 4, 2), noisyWall(1.5, 4, 3)));
  EXPECT_FALSE(same(noisyWall(1.5, 4, 2), noisyWall(1.5, 5, 2)));
}

TEST(KinectNoise, ColourNoiseIsLight) {
  DepthImage depth(640, 480, 1.0f);
  const Image<float> cosine(640, 480, 1.0f);
  ColourImage colour(640, 480, Rgb8{100, 150, 200});
  applyKinectNoise(depth, cosine, colour, 1, 0);
  double sum = 0, sum2 = 0;
  for (std::size_t i = 0; i < colour.size(); ++i) {
    const double e = colour[i].g - 150.0;
    sum += e, sum2 += e * e;
  }
  const double n = static_cast<double>(colour.size());
  EXPECT_NEAR(std::sqrt(sum2 / n - (sum / n) * (sum / n)), 2.0, 0.3);
  EXPECT_NEAR(sum / n, 0.0, 0.05);
}

TEST(KinectNoise, RejectsMismatchedImages) {
  DepthImage depth(64, 48, 1.0f);
  ColourImage colour;
  EXPECT_THROW(applyKinectNoise(depth, Image<float>(32, 48, 1.0f), colour, 0, 0), Error);
  ColourImage wrong(10, 10);
  EXPECT_THROW(applyKinectNoise(depth, Image<float>(64, 48, 1.0f), wrong, 0, 0), Error);
}

}  // namespace
}  // namespace rgbdslam::synth
