// Every vector path of the Highway kernels (include/rgbdslam/core/simd.h) against its scalar reference, on each
// instruction set this CPU has (RGBDSLAM_SIMD's paths, forced in-process with simd::setPath).
#include <gtest/gtest.h>

#include <cstring>
#include <limits>
#include <random>
#include <span>

#include "odometry/grid_kernels.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/simd.h"
#include "preprocess/preprocess_kernels.h"
#include "rgbdslam/preprocess/frame_pyramid.h"
#include "rgbdslam/odometry/distance_map.h"
#include "rgbdslam/odometry/grid_tracker.h"
#include "rgbdslam/synth/generator.h"

using namespace rgbdslam;

namespace {

/// The vector paths this CPU can run (each distinct Highway target once), then back to auto at the end.
std::vector<simd::Path> vectorPaths() {
  std::vector<simd::Path> paths;
  std::vector<std::string> seen;
  for (simd::Path p : {simd::Path::Sse4, simd::Path::Avx2, simd::Path::Avx512}) {
    simd::setPath(p);
    const std::string t = simd::simdReport()["kernels"]["grid.distance_map"];
    if (std::find(seen.begin(), seen.end(), t) == seen.end()) seen.push_back(t), paths.push_back(p);
  }
  simd::setPath(simd::Path::Auto);
  return paths;
}

struct RestoreAuto {
  ~RestoreAuto() { simd::setPath(simd::Path::Auto); }
};

Image<std::uint8_t> randomFeatures(int w, int h, double density, unsigned seed) {
  std::mt19937 rng(seed);
  std::bernoulli_distribution bit(density);
  Image<std::uint8_t> f(w, h, 0);
  for (std::size_t i = 0; i < f.size(); ++i) f[i] = bit(rng);
  return f;
}

}  // namespace

TEST(Simd, PathNamesRoundTripAndUnknownNamesFail) {
  for (simd::Path p : {simd::Path::Auto, simd::Path::Scalar, simd::Path::Sse4, simd::Path::Avx2, simd::Path::Avx512})
    EXPECT_EQ(simd::parsePath(simd::pathName(p)), p);
  EXPECT_THROW(simd::parsePath("avx3"), Error);
}

TEST(Simd, ReportNamesTheCpuAndEveryGridKernel) {
  RestoreAuto restore;
  const nlohmann::json auto_report = simd::simdReport();
  EXPECT_FALSE(auto_report["cpu_model"].get<std::string>().empty());
  ASSERT_FALSE(auto_report["cpu_targets"].empty());
  ASSERT_TRUE(auto_report["kernels"].contains("grid.distance_map"));
  // Auto picks the best target the CPU supports.
  EXPECT_EQ(auto_report["kernels"]["grid.distance_map"], auto_report["cpu_targets"][0]);
  simd::setPath(simd::Path::Scalar);
  const nlohmann::json scalar_report = simd::simdReport();
  EXPECT_EQ(scalar_report["requested"], "scalar");
  EXPECT_EQ(scalar_report["kernels"]["grid.distance_map"], "scalar");
  simd::setPath(simd::Path::Sse4);
  const std::string sse4 = simd::simdReport()["kernels"]["grid.hypothesis_scoring"];
  EXPECT_TRUE(sse4 == "SSE4" || sse4 == "SSSE3" || sse4 == "EMU128") << sse4;
}

TEST(Simd, DistanceMapRowStepsEqualTheRasterScansOnEveryPath) {
  RestoreAuto restore;
  for (const double density : {0.0005, 0.01, 0.3}) {
    for (const auto& [w, h] : std::vector<std::pair<int, int>>{{203, 151}, {640, 480}, {9, 5}, {1, 7}}) {
      const auto features = randomFeatures(w, h, density, unsigned(w * 7 + density * 1e4));
      DistanceMapOptions raster;
      raster.parallel = false;
      const DistanceMap ref = computeDistanceMap(features, raster);
      ASSERT_EQ(grid_kernels::computeDistanceMapTiled(features, {7, 13, true}).distance, ref.distance);
      std::vector<simd::Path> paths = vectorPaths();
      paths.push_back(simd::Path::Scalar);
      for (simd::Path p : paths) {
        simd::setPath(p);
        const DistanceMap m = computeDistanceMap(features);
        ASSERT_EQ(m.distance, ref.distance) << simd::pathName(p) << " " << w << "x" << h << " density " << density;
        // Ties may pick another feature at the same distance.
        for (std::size_t i = 0; i < m.nearest.size(); ++i) {
          if (ref.nearest[i] == DistanceMap::kNone) {
            ASSERT_EQ(m.nearest[i], DistanceMap::kNone);
            continue;
          }
          const int n = m.nearest[i];
          ASSERT_TRUE(features[std::size_t(n)]);
          ASSERT_EQ(std::max(std::abs(n % w - int(i % w)), std::abs(n / w - int(i / w))), m.distance[i]);
        }
      }
    }
  }
}

TEST(Simd, GridLikelihoodOfEveryPathMatchesTheScalarLoop) {
  RestoreAuto restore;
  synth::SynthOptions so;
  so.frames = 2;
  const synth::Generator gen(so);
  const PinholeCamera camera = gen.sensor().camera;
  GridOptions grid;
  grid.translation_steps = {3, 3, 3}, grid.rotation_steps = {3, 3, 3}, grid.refinements = 1;
  const Eigen::Isometry3d T_world_ref = gen.groundTruth()[0].T_world_cam;
  Eigen::Isometry3d T_ref_cur = Eigen::Isometry3d::Identity();
  T_ref_cur.translation() = Eigen::Vector3d(0.03, -0.02, 0.02);
  T_ref_cur.linear() = so3::exp(Eigen::Vector3d(0.03, -0.02, 0.04));
  const GridFrame ref = prepareGridFrame(gen.renderAt(T_world_ref).depth, camera, PyramidOptions{}, grid);
  const GridFrame cur = prepareGridFrame(gen.renderAt(T_world_ref * T_ref_cur).depth, camera, PyramidOptions{}, grid);
  ASSERT_GT(cur.features.samples, 100);
  GridOptions scalar_grid = grid;
  scalar_grid.simd = false;
  const GridSearchResult want = searchHypothesisGrid(cur.features, ref.features, Eigen::Isometry3d::Identity(), scalar_grid);
  ASSERT_TRUE(want.valid);
  for (simd::Path p : vectorPaths()) {
    simd::setPath(p);
    const GridSearchResult got = searchHypothesisGrid(cur.features, ref.features, Eigen::Isometry3d::Identity(), grid);
    ASSERT_TRUE(got.valid);
    // Same winner; the likelihood differs only by the summation order and the reciprocal's last bits.
    EXPECT_TRUE(got.T_ref_cur.isApprox(want.T_ref_cur, 1e-9)) << simd::pathName(p);
    EXPECT_NEAR(got.likelihood, want.likelihood, 1e-6 * want.likelihood) << simd::pathName(p);
  }
}

TEST(Simd, GridLikelihoodKernelMatchesScoreHypothesisAtManyShifts) {
  RestoreAuto restore;
  synth::SynthOptions so;
  so.frames = 1;
  const synth::Generator gen(so);
  const PinholeCamera camera = gen.sensor().camera;
  GridOptions grid;
  const Eigen::Isometry3d T_world_ref = gen.groundTruth()[0].T_world_cam;
  const GridFrame ref = prepareGridFrame(gen.renderAt(T_world_ref).depth, camera, PyramidOptions{}, grid);
  const GridFeatures& f = ref.features;
  const grid_kernels::Samples samples{f.weight.data(), f.contour_begin.data(), f.contour_length_padded.data(),
                                      int(f.contour_length.size()), f.total_length};
  const PinholeCamera& c = f.camera;
  const grid_kernels::Projection p{float(c.fx), float(c.fy), float(c.cx), float(c.cy), float(c.width - 1),
                                   float(c.height - 1), c.width,
                                   reinterpret_cast<const float*>(f.nearest_point.data()), float(grid.max_distance)};
  std::vector<float> s(f.contour_length_padded.size());
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> shift(-0.2f, 0.2f);
  for (simd::Path path : vectorPaths()) {
    simd::setPath(path);
    int close = 0;
    for (int k = 0; k < 20; ++k) {
      const float ox = shift(rng), oy = shift(rng), oz = k == 0 ? -10.0f : shift(rng);  // k = 0: all behind
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.translation() = Eigen::Vector3d(ox, oy, oz);
      const double want = scoreHypothesis(f, f, T, grid).likelihood;
      const double got = grid_kernels::likelihood(samples, f.x.data(), f.y.data(), f.z.data(), ox, oy, oz, p,
                                                  float(grid.alpha), s.data());
      // scoreHypothesis maps the samples in double and divides; the kernel adds float offsets and uses a
      // refined reciprocal, so a sample on a pixel boundary may round to the neighbouring pixel (measured: one
      // shift in 20 differs by 1e-4 relative, the others by < 1e-6).
      EXPECT_NEAR(got, want, 1e-3 * want + 1e-12) << simd::pathName(path) << " shift " << k;
      close += std::abs(got - want) <= 1e-5 * want + 1e-12;
    }
    EXPECT_GE(close, 16) << simd::pathName(path);
  }
}

TEST(Simd, GridLikelihoodKernelIsBitIdenticalToItsScalarTwinOnEveryPath) {
  RestoreAuto restore;
  synth::SynthOptions so;
  so.frames = 1;
  const synth::Generator gen(so);
  const PinholeCamera camera = gen.sensor().camera;
  GridOptions grid;
  const Eigen::Isometry3d T_world_ref = gen.groundTruth()[0].T_world_cam;
  const GridFrame ref = prepareGridFrame(gen.renderAt(T_world_ref).depth, camera, PyramidOptions{}, grid);
  const GridFeatures& f = ref.features;
  ASSERT_GT(f.samples, 100);
  const grid_kernels::Samples samples{f.weight.data(), f.contour_begin.data(), f.contour_length_padded.data(),
                                      int(f.contour_length.size()), f.total_length};
  const PinholeCamera& c = f.camera;
  const grid_kernels::Projection p{float(c.fx), float(c.fy), float(c.cx), float(c.cy), float(c.width - 1),
                                   float(c.height - 1), c.width,
                                   reinterpret_cast<const float*>(f.nearest_point.data()), float(grid.max_distance)};
  const std::size_t n = f.x.size();
  std::vector<float> zx(n), zy(n), zz(n), s(f.contour_length_padded.size()), s_twin(s.size());
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> shift(-0.3f, 0.3f), angle(-0.3f, 0.3f);
  for (simd::Path path : vectorPaths()) {
    simd::setPath(path);
    const grid_kernels::KernelShape shape = grid_kernels::likelihoodShape();
    int distinct = 0;
    double last = -1;
    for (int k = 0; k < 60; ++k) {
      // Rotated samples (as the grid search feeds them), shifted: in front, partly behind (k % 10 == 0: z - 1.5 m),
      // partly outside the image (the clamped border).
      const Eigen::Matrix3f R = so3::exp(Eigen::Vector3d(angle(rng), angle(rng), angle(rng))).cast<float>();
      for (std::size_t j = 0; j < n; ++j) {
        const Eigen::Vector3f z = R * Eigen::Vector3f(f.x[j], f.y[j], f.z[j]);
        zx[j] = z.x(), zy[j] = z.y(), zz[j] = z.z();
      }
      const float ox = shift(rng), oy = shift(rng), oz = k % 10 == 0 ? -1.5f : shift(rng);
      const double got = grid_kernels::likelihood(samples, zx.data(), zy.data(), zz.data(), ox, oy, oz, p,
                                                  float(grid.alpha), s.data());
      const double want = grid_kernels::likelihoodScalar(samples, zx.data(), zy.data(), zz.data(), ox, oy, oz, p,
                                                         float(grid.alpha), s_twin.data(), shape);
      ASSERT_EQ(got, want) << simd::pathName(path) << " (" << shape.lanes << " lanes) at shift " << k;
      for (int ci = 0; ci < samples.contours; ++ci) ASSERT_EQ(s[ci], s_twin[ci]) << simd::pathName(path) << " contour " << ci;
      ASSERT_GT(got, 0.0);
      ASSERT_LE(got, 1.0);
      distinct += got != last, last = got;
    }
    EXPECT_GT(distinct, 50) << simd::pathName(path);  // the shifts really moved the score
  }
}

namespace {
DepthImage randomDepth(int w, int h, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> depth(0.0f, 5.0f), step(-0.05f, 0.05f);
  std::uniform_int_distribution<int> kind(0, 19);
  DepthImage d(w, h);
  float base = 1.5f;
  for (std::size_t i = 0; i < d.size(); ++i) {
    const int k = kind(rng);
    base = std::clamp(base + step(rng), 0.2f, 4.5f);
    d[i] = k == 0 ? 0.0f : k == 1 ? depth(rng) : k == 2 ? std::numeric_limits<float>::quiet_NaN() : base;
  }
  return d;
}
}  // namespace

TEST(Simd, BilateralFilterWithFoldedClippingIsBitIdenticalOnEveryPath) {
  RestoreAuto restore;
  PyramidOptions po;
  po.levels = 1;
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{640, 480}, {37, 11}, {3, 3}, {1, 5}}) {
    const DepthImage raw = randomDepth(w, h, unsigned(w + h));
    DepthImage clipped = raw;
    for (float& d : clipped.data() ? std::span<float>(clipped.data(), clipped.size()) : std::span<float>())
      if (!(d >= po.min_depth && d <= po.max_depth)) d = 0;
    const DepthImage want = bilateralFilterDepthReference(clipped, po.bilateral);
    std::vector<simd::Path> paths = vectorPaths();
    paths.push_back(simd::Path::Scalar);
    for (simd::Path p : paths) {
      simd::setPath(p);
      const DepthImage folded = buildFramePyramid(raw, [&] {
        PinholeCamera c;
        c.width = w, c.height = h, c.fx = c.fy = 500, c.cx = w / 2.0, c.cy = h / 2.0;
        return c;
      }(), po).levels[0].depth;
      const DepthImage plain = bilateralFilterDepth(clipped, po.bilateral);
      for (std::size_t i = 0; i < want.size(); ++i) {
        ASSERT_EQ(std::memcmp(&folded[i], &want[i], 4), 0) << simd::pathName(p) << " pixel " << i << ": "
                                                          << folded[i] << " vs " << want[i];
        ASSERT_EQ(std::memcmp(&plain[i], &want[i], 4), 0) << simd::pathName(p) << " pixel " << i;
      }
    }
  }
}

TEST(Simd, UndistortionGathersEqualThePerPixelRounding) {
  PinholeCamera cam;
  cam.width = 160, cam.height = 120, cam.fx = 130, cam.fy = 131, cam.cx = 80.3, cam.cy = 59.1;
  cam.distortion = {0.26, -0.95, -0.005, 0.002, 1.16};  // fr1-like, strong
  const UndistortMap map = makeUndistortMap(cam);
  const DepthImage raw = randomDepth(160, 120, 5);
  ColourImage colour(160, 120);
  for (std::size_t i = 0; i < colour.size(); ++i)
    colour[i] = {std::uint8_t(i * 7), std::uint8_t(i * 13 + 5), std::uint8_t(255 - i % 256)};
  const DepthImage d = undistortDepth(raw, map);
  const ColourImage c = undistortColour(colour, map);
  int outside = 0;
  for (int v = 0; v < 120; ++v)
    for (int u = 0; u < 160; ++u) {
      const std::size_t i = std::size_t(v) * 160 + u;
      // The per-pixel formulas of the original passes (the twins of the precomputed sources).
      const float mu = map.map_u[i], mv = map.map_v[i];
      const int su = int(std::lround(mu)), sv = int(std::lround(mv));
      const float want = raw.inside(su, sv) ? raw(su, sv) : 0.0f;
      ASSERT_EQ(std::memcmp(&d[i], &want, 4), 0) << u << "," << v;
      const int x0 = int(std::floor(mu)), y0 = int(std::floor(mv));
      if (x0 < 0 || y0 < 0 || x0 + 1 >= 160 || y0 + 1 >= 120) {
        ++outside;
        ASSERT_EQ(c[i], Rgb8{}) << u << "," << v;
        continue;
      }
      const float ax = mu - x0, ay = mv - y0;
      auto mix = [&](auto ch) {
        const float top = (1 - ax) * ch(colour(x0, y0)) + ax * ch(colour(x0 + 1, y0));
        const float bottom = (1 - ax) * ch(colour(x0, y0 + 1)) + ax * ch(colour(x0 + 1, y0 + 1));
        return std::uint8_t((1 - ay) * top + ay * bottom + 0.5f);
      };
      const Rgb8 wc{mix([](Rgb8 p) { return float(p.r); }), mix([](Rgb8 p) { return float(p.g); }),
                    mix([](Rgb8 p) { return float(p.b); })};
      ASSERT_EQ(c[i], wc) << u << "," << v;
    }
  EXPECT_GT(outside, 0);  // the distortion pulls some ideal pixels outside the raw image
}

TEST(Simd, NearestPointTableRowsAreBitIdenticalOnEveryPath) {
  RestoreAuto restore;
  for (const int W : {640, 13, 3}) {
    const int H = 9;
    const auto features = randomFeatures(W, H, 0.05, unsigned(W));
    const DistanceMap m = computeDistanceMap(features);
    DepthImage depth(W, H);
    for (std::size_t i = 0; i < depth.size(); ++i) depth[i] = 0.5f + 0.37f * float(i % 11);
    const grid_kernels::NearestPointTable t{m.nearest.data(), depth.data(), W, 525.0f, 524.0f, 319.5f, 239.5f};
    std::vector<float> want(4 * std::size_t(W)), got(want.size());
    std::vector<simd::Path> paths = vectorPaths();
    paths.push_back(simd::Path::Scalar);
    for (int v = 0; v < H; ++v) {
      grid_kernels::nearestPointsRowScalar(t, v, want.data());
      for (simd::Path p : paths) {
        simd::setPath(p);
        std::fill(got.begin(), got.end(), -1.0f);
        grid_kernels::nearestPointsRow(t, v, got.data());
        ASSERT_EQ(std::memcmp(got.data(), want.data(), got.size() * 4), 0) << simd::pathName(p) << " row " << v;
      }
    }
  }
}
