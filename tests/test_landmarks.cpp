// Landmark extraction (seed 000 Sect. 3.1 / 5.1): border clipping, exactly N landmarks, only valid
// pixels inside the band, determinism for a seed, uniform vs random subsampling, foreground cut,
// Eq. 4 packing; and the whole preprocessing chain on a real TUM frame.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <set>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/preprocess/colour.h"
#include "rgbdslam/preprocess/filters.h"
#include "rgbdslam/preprocess/landmarks.h"
#include "test_util.h"

using namespace rgbdslam;

namespace {

PinholeCamera camera320() {
  PinholeCamera c;
  c.width = 320, c.height = 240;
  c.fx = c.fy = 260.0, c.cx = 159.5, c.cy = 119.5;
  return c;
}

/// Depth: a plane at 2 m with 30 % random holes, a box at 0.8 m in the left half; colour from the pixel.
RgbdFrame sceneFrame() {
  const PinholeCamera cam = camera320();
  std::mt19937 rng(4);
  std::bernoulli_distribution hole(0.3);
  RgbdFrame f;
  f.depth = DepthImage(cam.width, cam.height);
  f.colour = ColourImage(cam.width, cam.height);
  for (int v = 0; v < cam.height; ++v)
    for (int u = 0; u < cam.width; ++u) {
      const bool box = u >= 60 && u < 140 && v >= 60 && v < 180;
      f.depth(u, v) = hole(rng) ? 0.0f : box ? 0.8f : 2.0f;
      f.colour(u, v) = {std::uint8_t(u % 256), std::uint8_t(v), std::uint8_t(box ? 200 : 20)};
    }
  return f;
}

/// Fraction of the band's 4x4 tiles whose landmark count is within +-tolerance of the mean.
double balancedTiles(const Landmarks& l, int u0, int u1, int v0, int v1, double tolerance) {
  int tiles[4][4] = {};
  for (std::size_t k = 0; k < l.size(); ++k) ++tiles[(l.v[k] - v0) * 4 / (v1 - v0)][(l.u[k] - u0) * 4 / (u1 - u0)];
  const double mean = double(l.size()) / 16;
  int balanced = 0;
  for (auto& row : tiles)
    for (int t : row) balanced += std::abs(t - mean) <= tolerance * mean;
  return balanced / 16.0;
}

}  // namespace

TEST(Landmarks, BorderBandIsClippedAndEveryPointIsKeptWithoutSubsampling) {
  const PinholeCamera cam = camera320();
  const DepthImage plane(cam.width, cam.height, 2.0f);
  LandmarkOptions o;
  o.count = 0;  // keep all
  const Landmarks all = extractLandmarks(plane, {}, cam, o);
  // 10 % of 320 = 32 columns and 10 % of 240 = 24 rows on each side.
  EXPECT_EQ(all.size(), std::size_t(320 - 64) * (240 - 48));
  EXPECT_EQ(*std::min_element(all.u.begin(), all.u.end()), 32);
  EXPECT_EQ(*std::max_element(all.u.begin(), all.u.end()), 287);
  EXPECT_EQ(*std::min_element(all.v.begin(), all.v.end()), 24);
  EXPECT_EQ(*std::max_element(all.v.begin(), all.v.end()), 215);
  EXPECT_FLOAT_EQ(all.r[0], 1.0f / 3.0f);  // no colour: grey chromaticity
  o.border_fraction = 0.0;
  EXPECT_EQ(extractLandmarks(plane, {}, cam, o).size(), std::size_t(320) * 240);
  o.border_fraction = 0.25;
  EXPECT_EQ(extractLandmarks(plane, {}, cam, o).size(), std::size_t(160) * 120);
}

TEST(Landmarks, ExactlyNValidPointsInsideTheBandWithPositionsAndColours) {
  const RgbdFrame frame = sceneFrame();
  const PinholeCamera cam = camera320();
  for (const char* sampling : {"random", "uniform"}) {
    SCOPED_TRACE(sampling);
    LandmarkOptions o;
    o.count = 5000;
    o.sampling = sampling;
    const Landmarks l = extractLandmarks(frame, cam, o);
    ASSERT_EQ(l.size(), 5000u);
    ASSERT_EQ(l.r.size(), 5000u);
    ASSERT_EQ(l.v.size(), 5000u);
    std::set<std::pair<int, int>> pixels;
    for (std::size_t k = 0; k < l.size(); ++k) {
      const int u = l.u[k], v = l.v[k];
      ASSERT_TRUE(u >= 32 && u < 288 && v >= 24 && v < 216) << u << "," << v;
      ASSERT_TRUE(validDepth(frame.depth(u, v)));
      const Eigen::Vector3d p = cam.backproject(u, v, frame.depth(u, v));
      ASSERT_NEAR(l.x[k], p.x(), 1e-6);
      ASSERT_NEAR(l.y[k], p.y(), 1e-6);
      ASSERT_FLOAT_EQ(l.z[k], frame.depth(u, v));
      const Eigen::Vector3f c = normalisedRgb(frame.colour(u, v));
      ASSERT_FLOAT_EQ(l.g[k], c.y());
      ASSERT_NEAR(l.r[k] + l.g[k] + l.b[k], 1.0f, 1e-6f);
      pixels.insert({u, v});
    }
    EXPECT_EQ(pixels.size(), l.size()) << "a pixel was taken twice";
  }
  // Fewer candidates than N: all of them.
  LandmarkOptions o;
  o.count = 1000000;
  const Landmarks l = extractLandmarks(frame, cam, o);
  o.count = 0;
  EXPECT_EQ(l.size(), extractLandmarks(frame, cam, o).size());
  EXPECT_GT(l.size(), 30000u);
}

TEST(Landmarks, RandomIsDeterministicForASeedAndUniformIgnoresIt) {
  const RgbdFrame frame = sceneFrame();
  LandmarkOptions o;
  o.count = 2000;
  const Landmarks a = extractLandmarks(frame, camera320(), o), b = extractLandmarks(frame, camera320(), o);
  EXPECT_EQ(a.u, b.u);
  EXPECT_EQ(a.v, b.v);
  o.seed = 2;
  const Landmarks c = extractLandmarks(frame, camera320(), o);
  EXPECT_TRUE(a.u != c.u || a.v != c.v) << "another seed must draw other landmarks";
  o.sampling = "uniform";
  const Landmarks u1 = extractLandmarks(frame, camera320(), o);
  o.seed = 99;
  const Landmarks u2 = extractLandmarks(frame, camera320(), o);
  EXPECT_EQ(u1.u, u2.u);
  EXPECT_EQ(u1.v, u2.v);
  EXPECT_TRUE(u1.u != a.u || u1.v != a.v);
}

TEST(Landmarks, UniformSamplingCoversTheBandEvenly) {
  const PinholeCamera cam = camera320();
  const DepthImage plane(cam.width, cam.height, 2.0f);
  LandmarkOptions o;
  o.count = 1600;
  o.sampling = "uniform";
  const Landmarks uniform = extractLandmarks(plane, {}, cam, o);
  ASSERT_EQ(uniform.size(), 1600u);
  // A grid puts 100 +- a row's worth in each of the 16 tiles; random draws scatter like Poisson (+-10).
  EXPECT_EQ(balancedTiles(uniform, 32, 288, 24, 216, 0.12), 1.0);
  // Nearest-neighbour spacing on a grid is nearly constant; random sampling leaves near-coincident points.
  auto min_spacing = [](const Landmarks& l) {
    int best = 1 << 30;
    for (std::size_t i = 0; i < l.size(); ++i)
      for (std::size_t j = i + 1; j < l.size(); ++j) {
        const int du = l.u[i] - l.u[j], dv = l.v[i] - l.v[j];
        best = std::min(best, du * du + dv * dv);
      }
    return best;
  };
  EXPECT_GE(min_spacing(uniform), 4 * 4);  // grid step sqrt(256 * 192 / 1600) ~ 5.5 px
  o.sampling = "random";
  EXPECT_LE(min_spacing(extractLandmarks(plane, {}, cam, o)), 2);
}

TEST(Landmarks, ForegroundCutKeepsOnlyNearPoints) {
  const RgbdFrame frame = sceneFrame();
  LandmarkOptions o;
  o.count = 0;
  o.foreground_depth = 1.0f;
  const Landmarks near = extractLandmarks(frame, camera320(), o);
  int box_pixels = 0;
  for (int v = 60; v < 180; ++v)
    for (int u = 60; u < 140; ++u) box_pixels += validDepth(frame.depth(u, v));
  EXPECT_EQ(near.size(), std::size_t(box_pixels));  // the box lies inside the band
  for (std::size_t k = 0; k < near.size(); ++k) ASSERT_LT(near.z[k], 1.0f);
  o.count = 1000;
  const Landmarks sub = extractLandmarks(frame, camera320(), o);
  EXPECT_EQ(sub.size(), 1000u);
  EXPECT_LT(*std::max_element(sub.z.begin(), sub.z.end()), 1.0f);
}

TEST(Landmarks, PackingReproducesEquation4) {
  const RgbdFrame frame = sceneFrame();
  LandmarkOptions o;
  o.count = 50;
  const Landmarks l = extractLandmarks(frame, camera320(), o);
  for (const float alpha : {0.0f, 0.8f, 1.0f}) {
    const std::vector<float> rows = packPhotogeometric(l, alpha);
    ASSERT_EQ(rows.size(), 6 * l.size());
    for (std::size_t i = 0; i + 1 < l.size(); ++i) {
      const std::size_t j = i + 1;
      const double geometric = std::pow(l.x[i] - l.x[j], 2) + std::pow(l.y[i] - l.y[j], 2) + std::pow(l.z[i] - l.z[j], 2);
      const double photometric = std::pow(l.r[i] - l.r[j], 2) + std::pow(l.g[i] - l.g[j], 2) + std::pow(l.b[i] - l.b[j], 2);
      double packed = 0;
      for (int d = 0; d < 6; ++d) packed += std::pow(rows[6 * i + d] - rows[6 * j + d], 2);
      ASSERT_NEAR(packed, (1 - alpha) * geometric + alpha * photometric, 1e-5);
    }
  }
  EXPECT_THROW(packPhotogeometric(l, 1.5f), Error);
  // Geometry in millimetres (seed 000's unit): the geometric term is 1e6 times larger, the colour term unchanged.
  const std::vector<float> mm = packPhotogeometric(l, 0.8f, 0.001f);
  for (std::size_t i = 0; i + 1 < l.size(); ++i) {
    const std::size_t j = i + 1;
    const double geometric = std::pow(l.x[i] - l.x[j], 2) + std::pow(l.y[i] - l.y[j], 2) + std::pow(l.z[i] - l.z[j], 2);
    const double photometric = std::pow(l.r[i] - l.r[j], 2) + std::pow(l.g[i] - l.g[j], 2) + std::pow(l.b[i] - l.b[j], 2);
    double packed = 0;
    for (int d = 0; d < 6; ++d) packed += std::pow(mm[6 * i + d] - mm[6 * j + d], 2);
    const double expected = 0.2 * 1e6 * geometric + 0.8 * photometric;
    ASSERT_NEAR(packed, expected, 1e-5 * expected + 1e-6);
  }
  EXPECT_THROW(packPhotogeometric(l, 0.8f, 0.0f), Error);
}

TEST(Landmarks, BadInputIsAClearError) {
  const RgbdFrame frame = sceneFrame();
  auto message = [&](const DepthImage& depth, const ColourImage& colour, const PinholeCamera& cam,
                     const LandmarkOptions& o) -> std::string {
    try {
      extractLandmarks(depth, colour, cam, o);
    } catch (const Error& e) {
      return e.what();
    }
    return "no error";
  };
  LandmarkOptions o;
  PinholeCamera vga = camera320();
  vga.width = 640;
  EXPECT_NE(message(frame.depth, frame.colour, vga, o).find("camera is 640x240"), std::string::npos);
  EXPECT_NE(message(frame.depth, ColourImage(10, 10), camera320(), o).find("colour image is 10x10"), std::string::npos);
  o.sampling = "poisson";
  EXPECT_NE(message(frame.depth, frame.colour, camera320(), o).find("unknown sampling 'poisson'"), std::string::npos);
  o = {};
  o.border_fraction = 0.5;
  EXPECT_NE(message(frame.depth, frame.colour, camera320(), o).find("border_fraction"), std::string::npos);
  o = {};
  o.count = -1;
  EXPECT_NE(message(frame.depth, frame.colour, camera320(), o).find("count -1"), std::string::npos);
  o = {};
  o.foreground_depth = -1.0f;
  EXPECT_NE(message(frame.depth, frame.colour, camera320(), o).find("foreground_depth"), std::string::npos);
}

// The chain the tracker will run, on a real Kinect frame: undistort, filter (each configuration timed and
// printed for the record, never asserted), extract the default 16384 landmarks.
TEST(Landmarks, RealTumFrame) {
  RGBDSLAM_REQUIRE_DATA(folder, "tum_fr1_rpy_100");
  const TumDataset dataset(folder);
  const RgbdFrame raw = dataset.load(0);
  const UndistortMap map = makeUndistortMap(dataset.sensor().camera);
  RgbdFrame frame = raw;
  frame.depth = undistortDepth(raw.depth, map);
  frame.colour = undistortColour(raw.colour, map);
  const PinholeCamera cam = dataset.sensor().camera.ideal();

  struct Config {
    const char* label;
    const char* depth;
    const char* colour;
    int median_size;
  };
  const EdgePreservingOptions defaults;
  for (const Config& c : {Config{"depth median 3x3", "median", "none", 3}, Config{"depth median 5x5", "median", "none", 5},
                          Config{"depth bilateral", "bilateral", "none", 3}, Config{"depth guided self", "guided", "none", 3},
                          Config{"colour median 3x3", "none", "median", 3}, Config{"colour median 5x5", "none", "median", 5},
                          Config{"colour bilateral", "none", "bilateral", 3}, Config{"colour guided self", "none", "guided", 3},
                          Config{"defaults", defaults.depth.c_str(), defaults.colour.c_str(), defaults.median_size}}) {
    EdgePreservingOptions o;
    o.depth = c.depth, o.colour = c.colour, o.median_size = c.median_size;
    RgbdFrame f = frame;
    applyEdgePreservingFilters(f, o);  // warm-up
    f = frame;
    const Timer timer;
    applyEdgePreservingFilters(f, o);
    std::printf("  [filters] %-20s %7.2f ms on %dx%d\n", c.label, timer.elapsedMs(), f.depth.width(), f.depth.height());
    for (std::size_t i = 0; i < f.depth.size(); ++i) {
      if (!validDepth(frame.depth[i])) {
        ASSERT_EQ(f.depth[i], 0.0f) << c.label << ": a hole was filled";
      }
    }
  }

  RgbdFrame filtered = frame;
  applyEdgePreservingFilters(filtered, {});
  const Timer timer;
  const Landmarks l = extractLandmarks(filtered, cam);
  std::printf("  [landmarks] 16384 random in %.2f ms\n", timer.elapsedMs());
  ASSERT_EQ(l.size(), 16384u);
  for (std::size_t k = 0; k < l.size(); ++k) {
    ASSERT_TRUE(l.u[k] >= 64 && l.u[k] < 576 && l.v[k] >= 48 && l.v[k] < 432);
    ASSERT_TRUE(l.z[k] > 0.3f && l.z[k] < 6.0f) << l.z[k];  // Kinect v1 range
    ASSERT_NEAR(l.r[k] + l.g[k] + l.b[k], 1.0f, 1e-5f);
  }
  LandmarkOptions uniform;
  uniform.sampling = "uniform";
  EXPECT_EQ(extractLandmarks(filtered, cam, uniform).size(), 16384u);
  // Real colour is not grey everywhere: the photometric part carries information.
  const auto [lo, hi] = std::minmax_element(l.r.begin(), l.r.end());
  EXPECT_GT(*hi - *lo, 0.1f);
}

TEST(Landmarks, NormalSpaceSamplingGivesEachOrientationItsShare) {
  // Rusinkiewicz & Levoy 2001, Sect. 3.2: a floor facing the camera holds 90 % of the candidates and a wall
  // tilted 60 deg away the other 10 %; random sampling keeps that ratio, normal-space sampling halves it.
  const PinholeCamera cam = camera320();
  DepthImage depth(cam.width, cam.height, 2.0f);
  NormalMap normals(cam.width, cam.height, Eigen::Vector3f(0.0f, 0.0f, -1.0f));
  const Eigen::Vector3f tilted(std::sin(1.05f), 0.0f, -std::cos(1.05f));
  for (int v = 0; v < cam.height; ++v)
    for (int u = 0; u < cam.width; ++u)
      if (u >= 262) normals(u, v) = tilted;  // 26 of the band's 256 columns (u 32 .. 287)
  auto on_wall = [&](const Landmarks& l) {
    std::size_t n = 0;
    for (std::size_t k = 0; k < l.size(); ++k) n += l.u[k] >= 262;
    return double(n) / double(l.size());
  };
  LandmarkOptions o;
  o.count = 2000;
  EXPECT_NEAR(on_wall(extractLandmarks(depth, {}, cam, o, &normals)), 26.0 / 256.0, 0.03);  // random
  o.sampling = "normal-space";
  const Landmarks nss = extractLandmarks(depth, {}, cam, o, &normals);
  ASSERT_EQ(nss.size(), 2000u);
  EXPECT_NEAR(on_wall(nss), 0.5, 0.01);
  EXPECT_TRUE(std::is_sorted(nss.v.begin(), nss.v.end()));  // raster order, like the other samplings
  std::set<std::pair<int, int>> pixels;
  for (std::size_t k = 0; k < nss.size(); ++k) pixels.insert({nss.u[k], nss.v[k]});
  EXPECT_EQ(pixels.size(), nss.size()) << "a pixel was taken twice";
  // A bin that runs out leaves the rest to the others: still exactly N, all of the wall's pixels taken.
  o.count = 20000;
  const Landmarks more = extractLandmarks(depth, {}, cam, o, &normals);
  ASSERT_EQ(more.size(), 20000u);
  EXPECT_NEAR(on_wall(more) * 20000.0, 26.0 * 192.0, 0.5);
  // Deterministic for a seed; it needs the normal map.
  const Landmarks again = extractLandmarks(depth, {}, cam, o, &normals);
  EXPECT_EQ(more.u, again.u);
  EXPECT_THROW(extractLandmarks(depth, {}, cam, o), Error);
}
