// Every vector path of the Highway kernels (include/rgbdslam/core/simd.h) against its scalar reference, on each
// instruction set this CPU has (RGBDSLAM_SIMD's paths, forced in-process with simd::setPath).
#include <gtest/gtest.h>

#include <bit>
#include <cstring>
#include <functional>
#include <limits>
#include <random>
#include <span>

#include "gather_lanes.h"
#include "odometry/grid_kernels.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/simd.h"
#include "mapping/integrate_kernels.h"
#include "mapping/raycast_kernels.h"
#include "odometry/icp_kernels.h"
#include "odometry/contour_kernels.h"
#include "io/png_filters.h"
#include "preprocess/preprocess_kernels.h"
#include "rgbdslam/preprocess/colour.h"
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

/// The grid likelihood kernel's inputs on the synthetic room's first frame, matched against itself.
/// The samples of `f` rotated by R, as the grid search feeds them to the likelihood kernel.
void rotateSamples(const GridFeatures& f, const Eigen::Matrix3f& R, std::vector<float>& zx, std::vector<float>& zy,
                   std::vector<float>& zz) {
  for (std::size_t j = 0; j < f.x.size(); ++j) {
    const Eigen::Vector3f z = R * Eigen::Vector3f(f.x[j], f.y[j], f.z[j]);
    zx[j] = z.x(), zy[j] = z.y(), zz[j] = z.z();
  }
}

struct GridKernelInput {
  GridOptions grid;
  GridFrame ref;
  grid_kernels::Samples samples{};
  grid_kernels::Projection projection{};
  GridKernelInput() {
    synth::SynthOptions so;
    so.frames = 1;
    const synth::Generator gen(so);
    ref = prepareGridFrame(gen.renderAt(gen.groundTruth()[0].T_world_cam).depth, gen.sensor().camera, PyramidOptions{},
                           grid);
    const GridFeatures& f = ref.features;
    samples = {f.weight.data(), f.contour_begin.data(), f.contour_length_padded.data(), int(f.contour_length.size()),
               f.total_length};
    const PinholeCamera& c = f.camera;
    projection = {float(c.fx), float(c.fy), float(c.cx), float(c.cy), float(c.width - 1), float(c.height - 1),
                  c.width, reinterpret_cast<const float*>(f.nearest_point.data()), float(grid.max_distance)};
  }
  GridKernelInput(const GridKernelInput&) = delete;  // samples and projection point into ref

  /// Scratch for a test: the samples rotated by rotate() (zx, zy, zz) and the per-contour sums of the kernel (s)
  /// and of its scalar twin (s_twin).
  std::vector<float> zx, zy, zz, s, s_twin;
  void rotate(const Eigen::Matrix3f& R) {
    const GridFeatures& f = ref.features;
    for (std::vector<float>* v : {&zx, &zy, &zz}) v->resize(f.x.size());
    s.resize(f.contour_length_padded.size()), s_twin.resize(s.size());
    rotateSamples(f, R, zx, zy, zz);
  }
};


/// The synthetic room's first frame (reference) and a view moved by (translation, rotation vector) from it
/// (current), prepared for the hypothesis grid.
std::pair<GridFrame, GridFrame> syntheticGridPair(const GridOptions& grid, const Eigen::Vector3d& translation,
                                                  const Eigen::Vector3d& rotation) {
  synth::SynthOptions so;
  so.frames = 2;
  const synth::Generator gen(so);
  const PinholeCamera camera = gen.sensor().camera;
  const Eigen::Isometry3d T_world_ref = gen.groundTruth()[0].T_world_cam;
  Eigen::Isometry3d T_ref_cur = Eigen::Isometry3d::Identity();
  T_ref_cur.translation() = translation;
  T_ref_cur.linear() = so3::exp(rotation);
  return {prepareGridFrame(gen.renderAt(T_world_ref).depth, camera, PyramidOptions{}, grid),
          prepareGridFrame(gen.renderAt(T_world_ref * T_ref_cur).depth, camera, PyramidOptions{}, grid)};
}

}  // namespace

TEST(Simd, PathNamesRoundTripAndUnknownNamesFail) {
  for (simd::Path p : {simd::Path::Auto, simd::Path::Scalar, simd::Path::Sse4, simd::Path::Avx2, simd::Path::Avx512})
    EXPECT_EQ(simd::parsePath(simd::pathName(p)), p);
  EXPECT_THROW(simd::parsePath("avx3"), Error);
}

TEST(Simd, ReportNamesTheCpuAndEveryGridKernel) {
  RestoreAuto restore;
  simd::setPath(simd::Path::Auto);  // whatever RGBDSLAM_SIMD asks for in this test run's environment
  const nlohmann::json auto_report = simd::simdReport();
  EXPECT_FALSE(auto_report["cpu_model"].get<std::string>().empty());
  ASSERT_FALSE(auto_report["cpu_targets"].empty());
  ASSERT_TRUE(auto_report["kernels"].contains("grid.distance_map"));
  // Every dispatched per-frame kernel this binary has is named (run.json simd.kernels, issue 13).
  for (const char* kernel : {"grid.hypothesis_scoring", "mapping.integrate", "odometry.projective_icp",
                             "preprocess.bilateral_depth", "preprocess.normals", "core.undistort", "io.png_unfilter",
                             "grid.contour_gradient"})
    EXPECT_TRUE(auto_report["kernels"].contains(kernel)) << kernel;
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

// core/gather-inl.h: the gathers by scalar loads (the default on AMD CPUs) load what the gather instruction loads,
// bit for bit (NaN payloads, -0, denormals), for negative indices, unaligned byte offsets, repeats, and the
// array's first and last elements (the last pair and the last word end exactly at the array's end).
TEST(Simd, GathersByLoadsEqualTheGatherInstructionOnEveryPath) {
  RestoreAuto restore;
  struct RestoreGathers {
    simd::Gathers was = simd::gathers();
    ~RestoreGathers() { simd::setGathers(was); }
  } restore_gathers;
  constexpr int kSize = 4096, kN = 64 * 16;
  std::mt19937 rng(7);
  std::vector<float> values(kSize);
  std::vector<std::int32_t> words(kSize);
  for (int i = 0; i < kSize; ++i) {
    values[i] = std::bit_cast<float>(std::uint32_t(rng()));  // every bit pattern: NaNs, denormals, -0
    words[i] = std::int32_t(rng());
  }
  values[3] = -0.0f, values[4] = std::numeric_limits<float>::denorm_min();
  const float* base = values.data() + kSize / 2;
  std::uniform_int_distribution<int> near(-kSize / 2, kSize / 2 - 2), byte(0, 4 * kSize - 4);
  std::vector<std::int32_t> index(kN), offset(kN);
  for (int i = 0; i < kN; ++i) index[i] = near(rng), offset[i] = byte(rng);
  index[0] = -kSize / 2, index[1] = kSize / 2 - 2, index[2] = index[3] = 5;  // first, last pair, a repeat
  offset[0] = 0, offset[1] = 4 * kSize - 4, offset[2] = 1, offset[3] = 4 * kSize - 7;
  std::vector<float> want_gather(kN), want_first(kN), want_second(kN);
  std::vector<std::int32_t> want_bytes(kN);
  for (int i = 0; i < kN; ++i) {
    want_gather[i] = want_first[i] = base[index[i]], want_second[i] = base[index[i] + 1];
    std::memcpy(&want_bytes[i], reinterpret_cast<const std::uint8_t*>(words.data()) + offset[i], 4);
  }
  std::vector<std::string> ran;
  for (simd::Path p : vectorPaths())
    for (simd::Gathers g : {simd::Gathers::Instruction, simd::Gathers::Loads}) {
      simd::setPath(p);
      simd::setGathers(g);
      const std::string target = test::gatherLanesTarget();
      SCOPED_TRACE(target + (g == simd::Gathers::Loads ? ", loads" : ", instruction"));
      std::vector<float> gather(kN, 1.0f), first(kN, 1.0f), second(kN, 1.0f);
      std::vector<std::int32_t> bytes(kN, 1);
      test::gatherLanes({base, index.data(), words.data(), offset.data(), kN},
                        {gather.data(), first.data(), second.data(), bytes.data()});
      EXPECT_EQ(std::memcmp(gather.data(), want_gather.data(), kN * 4), 0);
      EXPECT_EQ(std::memcmp(first.data(), want_first.data(), kN * 4), 0);
      EXPECT_EQ(std::memcmp(second.data(), want_second.data(), kN * 4), 0);
      EXPECT_EQ(std::memcmp(bytes.data(), want_bytes.data(), kN * 4), 0);
      ran.push_back(target);
    }
  EXPECT_FALSE(ran.empty());
  RecordProperty("targets", ::testing::PrintToString(ran));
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
  GridOptions grid;
  grid.translation_steps = {3, 3, 3}, grid.rotation_steps = {3, 3, 3}, grid.refinements = 1;
  const auto [ref, cur] = syntheticGridPair(grid, {0.03, -0.02, 0.02}, {0.03, -0.02, 0.04});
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
  const GridKernelInput in;
  const GridOptions& grid = in.grid;
  const GridFeatures& f = in.ref.features;
  const grid_kernels::Samples& samples = in.samples;
  const grid_kernels::Projection& p = in.projection;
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
  GridKernelInput in;
  const grid_kernels::Samples& samples = in.samples;
  const grid_kernels::Projection& p = in.projection;
  const float alpha = float(in.grid.alpha);
  ASSERT_GT(in.ref.features.samples, 100);
  std::vector<float> &zx = in.zx, &zy = in.zy, &zz = in.zz, &s = in.s, &s_twin = in.s_twin;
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
      in.rotate(so3::exp(Eigen::Vector3d(angle(rng), angle(rng), angle(rng))).cast<float>());
      const float ox = shift(rng), oy = shift(rng), oz = k % 10 == 0 ? -1.5f : shift(rng);
      const double got = grid_kernels::likelihood(samples, zx.data(), zy.data(), zz.data(), ox, oy, oz, p, alpha, s.data());
      const double want = grid_kernels::likelihoodScalar(samples, zx.data(), zy.data(), zz.data(), ox, oy, oz, p, alpha,
                                                         s_twin.data(), shape);
      ASSERT_EQ(got, want) << simd::pathName(path) << " (" << shape.lanes << " lanes) at shift " << k;
      for (int ci = 0; ci < samples.contours; ++ci) ASSERT_EQ(s[ci], s_twin[ci]) << simd::pathName(path) << " contour " << ci;
      ASSERT_GT(got, 0.0);
      ASSERT_LE(got, 1.0);
      distinct += got != last, last = got;
    }
    EXPECT_GT(distinct, 50) << simd::pathName(path);  // the shifts really moved the score
  }
}

TEST(Simd, GridLikelihoodPruningStopsOnlyBelowTheBoundAndKeepsTheBitsOtherwise) {
  RestoreAuto restore;
  GridKernelInput in;
  const grid_kernels::Samples& samples = in.samples;
  const grid_kernels::Projection& p = in.projection;
  const float alpha = float(in.grid.alpha);
  ASSERT_GT(samples.contours, 4);
  std::vector<float> &zx = in.zx, &zy = in.zy, &zz = in.zz, &s = in.s, &s_twin = in.s_twin;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> shift(-0.2f, 0.2f), angle(-0.2f, 0.2f);
  std::uniform_real_distribution<double> bound(0.0, 1.0);
  for (simd::Path path : vectorPaths()) {
    simd::setPath(path);
    const grid_kernels::KernelShape shape = grid_kernels::likelihoodShape();
    int pruned = 0, kept = 0;
    for (int k = 0; k < 200; ++k) {
      in.rotate(so3::exp(Eigen::Vector3d(angle(rng), angle(rng), angle(rng))).cast<float>());
      const float ox = shift(rng) * (k % 4 == 0 ? 0.1f : 1.0f), oy = shift(rng), oz = shift(rng);
      const double whole = grid_kernels::likelihood(samples, zx.data(), zy.data(), zz.data(), ox, oy, oz, p, alpha, s.data());
      ASSERT_GT(whole, 0.0);
      // Bounds below and above the whole likelihood, some within a hair of it.
      const double at_least = k % 5 == 0 ? whole * (1.0 + (k % 2 ? 1e-9 : -1e-9)) : bound(rng);
      const double got =
          grid_kernels::likelihood(samples, zx.data(), zy.data(), zz.data(), ox, oy, oz, p, alpha, s.data(), at_least);
      const double twin = grid_kernels::likelihoodScalar(samples, zx.data(), zy.data(), zz.data(), ox, oy, oz, p, alpha,
                                                         s_twin.data(), shape, at_least);
      ASSERT_EQ(got, twin) << simd::pathName(path) << " at " << k;  // the same decision, the same bits
      if (got < 0.0) {
        ASSERT_LT(whole, at_least) << simd::pathName(path) << " pruned a hypothesis at or above its bound, at " << k;
        ++pruned;
      } else {
        ASSERT_EQ(got, whole) << simd::pathName(path) << " at " << k;
        ++kept;
      }
    }
    EXPECT_GT(pruned, 20) << simd::pathName(path);  // the bounds really cut some scoring short
    EXPECT_GT(kept, 20) << simd::pathName(path);
  }
}

TEST(Simd, GridSearchWithPruningFindsTheSameHypothesisAsScoringEveryOneWhole) {
  RestoreAuto restore;
  GridOptions grid;
  grid.translation_steps = {3, 3, 3}, grid.rotation_steps = {5, 5, 5}, grid.refinements = 1;
  const auto [ref, cur] = syntheticGridPair(grid, {0.04, -0.03, 0.02}, {0.05, -0.04, 0.06});
  GridOptions whole = grid;
  whole.prune = false;
  for (simd::Path p : vectorPaths()) {
    simd::setPath(p);
    const GridSearchResult want = searchHypothesisGrid(cur.features, ref.features, Eigen::Isometry3d::Identity(), whole);
    const GridSearchResult got = searchHypothesisGrid(cur.features, ref.features, Eigen::Isometry3d::Identity(), grid);
    ASSERT_TRUE(want.valid && got.valid);
    EXPECT_EQ(want.pruned, 0);
    EXPECT_GT(got.pruned, got.hypotheses / 4) << simd::pathName(p);
    EXPECT_EQ(got.hypotheses, want.hypotheses);
    EXPECT_TRUE(got.T_ref_cur.matrix() == want.T_ref_cur.matrix()) << simd::pathName(p);  // bit for bit
    EXPECT_EQ(got.likelihood, want.likelihood) << simd::pathName(p);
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

TEST(Simd, TsdfIntegrationOfABlockIsBitIdenticalOnEveryPath) {
  RestoreAuto restore;
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{640, 480}, {7, 5}}) {
    // Depths around 1-2 m with holes, NaNs and out-of-range values; random colours.
    DepthImage depth(w, h);
    ColourImage colour(w, h);
    for (std::size_t i = 0; i < depth.size(); ++i) {
      const float r = unit(rng);
      depth[i] = r < 0.05f ? 0.0f : r < 0.07f ? std::numeric_limits<float>::quiet_NaN() : r < 0.09f ? 9.0f : 1.0f + unit(rng);
      colour[i] = {std::uint8_t(rng()), std::uint8_t(rng()), std::uint8_t(rng())};
    }
    integrate_kernels::FrameView f;
    f.depth = depth.data();
    f.w = w, f.h = h;
    f.fx = f.fy = 0.8f * float(w), f.cx = 0.5f * float(w), f.cy = 0.5f * float(h);
    f.min_depth = 0.2f, f.max_depth = 4.0f, f.mu = 0.04f, f.inv_mu = 1.0f / 0.04f, f.max_weight = 100;
    int updated = 0, last_pixel_hits = 0;
    for (int trial = 0; trial < 300; ++trial) {
      // A block 0.5-2.5 m ahead, anywhere across (and beyond) the view, in a random orientation; some behind.
      const Eigen::Matrix3f R = Eigen::Quaternionf::UnitRandom().toRotationMatrix();
      integrate_kernels::BlockInCamera b;
      const float z = trial % 10 == 0 ? -0.05f : 0.5f + 2.0f * unit(rng);
      const float x = (unit(rng) - 0.5f) * 1.6f * z, y = (unit(rng) - 0.5f) * 1.4f * z;
      const float vs = 0.01f + 0.02f * unit(rng);
      for (int c = 0; c < 3; ++c) {
        b.origin[c] = c == 0 ? x : c == 1 ? y : z;
        b.step_x[c] = R(c, 0) * vs, b.step_y[c] = R(c, 1) * vs, b.step_z[c] = R(c, 2) * vs;
      }
      VoxelBlock start;
      for (Voxel& v : start.voxels) {
        const float r = unit(rng);
        v.weight = r < 0.3f ? 0 : r < 0.4f ? 100 : std::uint8_t(rng() % 100);
        v.tsdf = v.weight == 0 ? 1.0f : 2.0f * unit(rng) - 1.0f;
        v.colour = {std::uint8_t(rng()), std::uint8_t(rng()), std::uint8_t(rng())};
      }
      for (const bool with_colour : {true, false}) {
        f.colour = with_colour ? colour.data() : nullptr;
        VoxelBlock want = start;
        integrate_kernels::integrateBlockScalar(want.voxels.data(), b, f);
        for (int i = 0; i < kBlockVoxels; ++i)
          updated += std::memcmp(&want.voxels[i], &start.voxels[i], sizeof(Voxel)) != 0;
        std::vector<simd::Path> paths = vectorPaths();
        paths.push_back(simd::Path::Scalar);
        // The twin (a second volume's block with other content) ends as if it had been updated alone.
        VoxelBlock twin_start = start;
        for (Voxel& v : twin_start.voxels) v.weight = std::uint8_t(rng() % 101), v.tsdf = 2.0f * unit(rng) - 1.0f;
        VoxelBlock twin_want = twin_start;
        integrate_kernels::integrateBlockScalar(twin_want.voxels.data(), b, f);
        for (simd::Path p : paths) {
          simd::setPath(p);
          VoxelBlock got = start, twin = twin_start, alone = start;
          integrate_kernels::integrateBlock(got.voxels.data(), b, f, twin.voxels.data());
          integrate_kernels::integrateBlock(alone.voxels.data(), b, f);
          for (int i = 0; i < kBlockVoxels; ++i) {
            ASSERT_EQ(std::memcmp(&got.voxels[i], &want.voxels[i], sizeof(Voxel)), 0)
                << simd::pathName(p) << " " << w << "x" << h << " trial " << trial << " voxel " << i << " colour "
                << with_colour;
            ASSERT_EQ(std::memcmp(&alone.voxels[i], &want.voxels[i], sizeof(Voxel)), 0) << simd::pathName(p);
            ASSERT_EQ(std::memcmp(&twin.voxels[i], &twin_want.voxels[i], sizeof(Voxel)), 0)
                << "twin, " << simd::pathName(p) << " trial " << trial << " voxel " << i;
          }
        }
        simd::setPath(simd::Path::Auto);
      }
      // How often the bottom-right pixel (read one byte early) was used, to know the test covers it.
      for (int i = 0; i < kBlockVoxels; ++i) {
        const int x = i & 7, y = (i >> 3) & 7, zz = i >> 6;
        const float X = b.origin[0] + b.step_x[0] * x + b.step_y[0] * y + b.step_z[0] * zz;
        const float Y = b.origin[1] + b.step_x[1] * x + b.step_y[1] * y + b.step_z[1] * zz;
        const float Z = b.origin[2] + b.step_x[2] * x + b.step_y[2] * y + b.step_z[2] * zz;
        if (Z > 0 && int(f.fx * X / Z + f.cx + 0.5f) == w - 1 && int(f.fy * Y / Z + f.cy + 0.5f) == h - 1) ++last_pixel_hits;
      }
    }
    std::printf("integrate %dx%d: %d voxel updates compared, ~%d voxels on the last pixel\n", w, h, updated,
                last_pixel_hits);
    EXPECT_GT(updated, 1000);
    if (w < 10) EXPECT_GT(last_pixel_hits, 10);
  }
}

TEST(Simd, RayCastMarchStepIsBitIdenticalOnEveryPath) {
  // A 4x3x5-block grid (some cells without a block) around negative block coordinates, voxels of every kind
  // (unobserved, in front, behind within the band and beyond it, -0), and 32 lanes of every state marched for a
  // few steps from random starts in random directions (out of the grid too, and near the step limit).
  RestoreAuto restore;
  using namespace raycast_kernels;
  std::mt19937 rng(23);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  constexpr int nx = 4, ny = 3, nz = 5, cells = nx * ny * nz;
  std::vector<std::int32_t> ids(cells);
  std::vector<VoxelBlock> blocks(cells);
  for (int c = 0; c < cells; ++c) ids[c] = unit(rng) < 0.2f ? -1 : c;
  for (VoxelBlock& b : blocks)
    for (Voxel& v : b.voxels) {
      const float r = unit(rng);
      v.weight = r < 0.1f ? 0 : std::uint8_t(1 + rng() % 100);
      v.tsdf = r < 0.12f ? -0.0f : r < 0.2f ? -1.0f - unit(rng) : 2.2f * unit(rng) - 1.1f;
      v.colour = {std::uint8_t(rng()), std::uint8_t(rng()), std::uint8_t(rng())};
    }
  MarchGrid g;
  g.ids = ids.data();
  g.ox = -2, g.oy = -1, g.oz = -3;
  g.nx = nx, g.ny = ny, g.nz = nz;
  g.words = reinterpret_cast<const std::uint32_t*>(blocks.data());
  g.origin[0] = -8.3f, g.origin[1] = -3.9f, g.origin[2] = -20.1f;  // voxel units, inside the grid
  std::array<int, 5> outcomes{};
  int moved = 0;
  for (int trial = 0; trial < 300; ++trial) {
    MarchLanes start{};
    for (int k = 0; k < MarchLanes::kLanes; ++k) {
      const float r = unit(rng);
      start.state[k] = r < 0.8f ? kOn : r < 0.9f ? kIdle : kHit;
      start.z[k] = 30.0f * unit(rng);
      start.z_end[k] = unit(rng) < 0.1f ? 0.5f * start.z[k] : start.z[k] + 40.0f * unit(rng);
      start.voxel_dz[k] = 0.6f + 0.4f * unit(rng);
      start.mu_dz[k] = 4.0f * start.voxel_dz[k], start.block_dz[k] = 8.0f * start.voxel_dz[k];
      start.prev_z[k] = unit(rng), start.prev_sdf[k] = unit(rng), start.sdf[k] = -unit(rng);
      const Eigen::Vector3f dir = Eigen::Vector3f(unit(rng) - 0.5f, unit(rng) - 0.5f, unit(rng) - 0.3f).normalized();
      start.dir_x[k] = dir.x(), start.dir_y[k] = dir.y(), start.dir_z[k] = dir.z();
      start.step[k] = unit(rng) < 0.05f ? kMaxSteps - int(rng() % 3) : int(rng() % 100);
      start.prev_valid[k] = int(rng() % 2);
    }
    MarchLanes want = start;
    std::vector<MarchLanes> steps;
    for (int s = 0; s < 6; ++s) {
      marchStepScalar(g, want);
      steps.push_back(want);
    }
    for (int k = 0; k < MarchLanes::kLanes; ++k) {
      ++outcomes[std::size_t(want.state[k])];
      moved += want.z[k] != start.z[k];
    }
    std::vector<simd::Path> paths = vectorPaths();
    paths.push_back(simd::Path::Scalar);
    for (simd::Path p : paths) {
      simd::setPath(p);
      MarchLanes got = start;
      for (int s = 0; s < 6; ++s) {
        marchStep(g, got);
        ASSERT_EQ(std::memcmp(&got, &steps[std::size_t(s)], sizeof(MarchLanes)), 0)
            << simd::pathName(p) << " trial " << trial << " step " << s;
      }
    }
    simd::setPath(simd::Path::Auto);
  }
  std::printf("march: on %d, hit %d, miss %d, behind %d, idle %d; %d lanes moved\n", outcomes[kOn], outcomes[kHit],
              outcomes[kMiss], outcomes[kBehind], outcomes[kIdle], moved);
  for (int state : {kOn, kHit, kMiss, kBehind, kIdle}) EXPECT_GT(outcomes[std::size_t(state)], 100) << state;
}

TEST(Simd, RayCastCrossingRefinementIsBitIdenticalOnEveryPath) {
  // A tilted plane's truncated distance (with noise, unobserved voxels and a missing block) over a 4x4x4-block
  // grid, and lanes whose two march samples bracket the plane along rays from the camera centre: the Newton
  // refinement (one or two trilinear reads, cells across block faces) must give the scalar's crossing and colour.
  RestoreAuto restore;
  using namespace raycast_kernels;
  std::mt19937 rng(29);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  constexpr int n = 4, cells = n * n * n;
  std::vector<std::int32_t> ids(cells);
  std::vector<VoxelBlock> blocks(cells);
  for (int c = 0; c < cells; ++c) ids[c] = c == 21 ? -1 : c;
  const Eigen::Vector3f normal = Eigen::Vector3f(0.3f, -0.2f, -1.0f).normalized();
  const float offset = -16.0f, mu_voxels = 4.0f;  // plane n.p = offset, p in voxel units (global)
  const auto field = [&](const Eigen::Vector3f& p) { return std::clamp((normal.dot(p) - offset) / mu_voxels, -1.0f, 1.0f); };
  for (int c = 0; c < cells; ++c)
    for (int i = 0; i < kBlockVoxels; ++i) {
      const int bx = c % n, by = (c / n) % n, bz = c / (n * n);
      const Eigen::Vector3f p(float(bx * 8 + (i & 7) - 8), float(by * 8 + ((i >> 3) & 7) - 8), float(bz * 8 + (i >> 6)));
      Voxel& v = blocks[std::size_t(c)].voxels[std::size_t(i)];
      v.weight = unit(rng) < 0.02f ? 0 : std::uint8_t(1 + rng() % 100);
      v.tsdf = field(p) + 0.05f * (unit(rng) - 0.5f);
      v.colour = {std::uint8_t(rng()), std::uint8_t(rng()), std::uint8_t(rng())};
    }
  MarchGrid g;
  g.ids = ids.data();
  g.ox = -1, g.oy = -1, g.oz = 0;
  g.nx = g.ny = g.nz = n;
  g.words = reinterpret_cast<const std::uint32_t*>(blocks.data());
  g.origin[0] = 3.2f, g.origin[1] = 2.7f, g.origin[2] = 0.4f;
  int refined = 0, bracketed = 0;
  for (int trial = 0; trial < 400; ++trial) {
    MarchLanes l{};
    for (int k = 0; k < MarchLanes::kLanes; ++k) {
      l.state[k] = unit(rng) < 0.9f ? kHit : kIdle;
      const Eigen::Vector3f dir(0.6f * (unit(rng) - 0.5f), 0.6f * (unit(rng) - 0.5f), 1.0f);  // per unit z
      l.dir_x[k] = dir.x(), l.dir_y[k] = dir.y(), l.dir_z[k] = dir.z();
      const Eigen::Vector3f o(g.origin[0], g.origin[1], g.origin[2]);
      const float z_cross = (offset - normal.dot(o)) / normal.dot(dir);
      l.voxel_dz[k] = 1.0f / dir.norm();
      l.prev_z[k] = z_cross - 1.5f * unit(rng) * l.voxel_dz[k];
      l.z[k] = z_cross + 1.5f * unit(rng) * l.voxel_dz[k] + 1e-3f;
      l.prev_sdf[k] = std::max(1e-3f, field(o + dir * l.prev_z[k]) + 0.02f * unit(rng));
      l.sdf[k] = std::min(-1e-3f, field(o + dir * l.z[k]) - 0.02f * unit(rng));
    }
    for (const bool colour : {true, false}) {
      RefinedLanes want;
      refineHitsScalar(g, l, colour, want);
      for (int k = 0; k < MarchLanes::kLanes; ++k)
        if (l.state[k] == kHit) ++(want.done[k] ? refined : bracketed);
      std::vector<simd::Path> paths = vectorPaths();
      paths.push_back(simd::Path::Scalar);
      for (simd::Path p : paths) {
        simd::setPath(p);
        RefinedLanes got;
        refineHits(g, l, colour, got);
        for (int k = 0; k < MarchLanes::kLanes; ++k) {
          ASSERT_EQ(got.done[k], want.done[k]) << simd::pathName(p) << " trial " << trial << " lane " << k;
          if (!want.done[k]) continue;
          for (const auto& [a, b] : {std::pair{got.zs[k], want.zs[k]}, {got.r[k], want.r[k]}, {got.g[k], want.g[k]},
                                     {got.b[k], want.b[k]}})
            ASSERT_EQ(std::memcmp(&a, &b, sizeof(float)), 0) << simd::pathName(p) << " trial " << trial << " lane " << k;
        }
      }
      simd::setPath(simd::Path::Auto);
    }
  }
  std::printf("crossings: %d refined, %d left to the bracketed search\n", refined, bracketed);
  EXPECT_GT(refined, 10000);
  EXPECT_GT(bracketed, 100);
}

TEST(Simd, TsdfAllocationSamplesAreBitIdenticalOnEveryPath) {
  RestoreAuto restore;
  std::mt19937 rng(23);
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  int compared = 0, fresh_bits = 0, repeats = 0;
  for (const int w : {640, 641, 33, 7, 1}) {
    for (const int stride : {1, 2, 3}) {
      // A row of depths around 0.5-3.5 m with holes, NaNs and out-of-range values.
      std::vector<float> depth(static_cast<std::size_t>(w));
      for (float& d : depth) {
        const float r = unit(rng);
        d = r < 0.05f ? 0.0f : r < 0.07f ? std::numeric_limits<float>::quiet_NaN() : r < 0.09f ? 9.0f : 0.5f + 3.0f * unit(rng);
      }
      for (int trial = 0; trial < 20; ++trial) {
        integrate_kernels::AllocationRow a;
        a.depth = depth.data();
        a.w = w, a.v = int(rng() % 480), a.stride = stride;
        a.band_samples = trial % 7 == 6 ? 40 : 1 + trial % 5;  // 40: more than `fresh` has bits
        a.fx = 517.3f, a.fy = 516.5f, a.cx = 318.6f, a.cy = 255.3f;
        a.min_depth = 0.1f, a.max_depth = 4.0f;
        const Eigen::Matrix3f R = Eigen::Quaternionf::UnitRandom().toRotationMatrix();
        for (int r = 0; r < 3; ++r) {
          a.t[r] = 4.0f * (unit(rng) - 0.5f);
          for (int c = 0; c < 3; ++c) a.R[r][c] = R(r, c);
        }
        a.mu = 0.02f + 0.04f * unit(rng);
        a.band_step = a.band_samples > 1 ? 2.0f * a.mu / float(a.band_samples - 1) : 0.0f;
        a.inv_block = 1.0f / (0.04f + 0.08f * unit(rng));
        const int rays = (w + stride - 1) / stride;
        integrate_kernels::AllocationSamples want;
        want.resize(rays, rays, a.band_samples);
        for (int j = 0; j < rays; ++j) integrate_kernels::allocationRayScalar(a, j, want);
        integrate_kernels::freshSamplesScalar(a.band_samples, want);
        // The scalar twin against the plain Eigen form of the same ray (tsdf_volume.cpp before the kernel).
        for (int j = 0; j < rays; ++j) {
          const int u = j * stride;
          const float d = depth[std::size_t(u)];
          ASSERT_EQ(bool(want.valid[j]), d >= a.min_depth && d <= a.max_depth);
          if (!want.valid[j]) continue;
          const Eigen::Vector3f p_cam((float(u) - a.cx) / a.fx * d, (float(a.v) - a.cy) / a.fy * d, d);
          const Eigen::Vector3f dir = R * (p_cam / p_cam.norm());
          const Eigen::Vector3f p = R * p_cam + Eigen::Vector3f(a.t[0], a.t[1], a.t[2]);
          for (int k = 0; k < a.band_samples; ++k) {
            const Eigen::Vector3f q = (p + dir * (-a.mu + a.band_step * float(k))) * a.inv_block;
            const std::size_t at = std::size_t(k) * want.padded + j;
            EXPECT_NEAR(want.x[at], std::floor(q.x()), 1) << "ray " << j << " sample " << k;
            EXPECT_NEAR(want.y[at], std::floor(q.y()), 1);
            EXPECT_NEAR(want.z[at], std::floor(q.z()), 1);
          }
        }
        std::vector<simd::Path> paths = vectorPaths();
        paths.push_back(simd::Path::Scalar);
        for (simd::Path path : paths) {
          simd::setPath(path);
          integrate_kernels::AllocationSamples got;
          integrate_kernels::allocationSamples(a, got);
          ASSERT_EQ(got.rays, rays);
          ASSERT_GE(got.padded, rays);
          for (int j = 0; j < rays; ++j) {
            ASSERT_EQ(got.valid[j], want.valid[j]) << simd::pathName(path) << " w " << w << " ray " << j;
            if (!want.valid[j]) continue;
            for (int k = 0; k < a.band_samples; ++k) {
              const std::size_t g = std::size_t(k) * got.padded + j, e = std::size_t(k) * want.padded + j;
              ASSERT_EQ(got.x[g], want.x[e]) << simd::pathName(path) << " w " << w << " ray " << j << " sample " << k;
              ASSERT_EQ(got.y[g], want.y[e]) << simd::pathName(path);
              ASSERT_EQ(got.z[g], want.z[e]) << simd::pathName(path);
              ++compared;
            }
          }
          for (int j = 0; j < rays; ++j) {
            ASSERT_EQ(got.fresh[j], want.fresh[j]) << simd::pathName(path) << " w " << w << " ray " << j;
            fresh_bits += std::popcount(want.fresh[j] == integrate_kernels::kAlwaysFresh ? 0u : want.fresh[j]);
            repeats += want.valid[j] && want.fresh[j] != integrate_kernels::kAlwaysFresh &&
                       std::popcount(want.fresh[j]) < a.band_samples;
          }
        }
        simd::setPath(simd::Path::Auto);
      }
    }
  }
  EXPECT_GT(compared, 20000);
  // Both kinds of sample occur: in a block the previous ray's same sample lies in, and in another.
  EXPECT_GT(fresh_bits, 100);
  EXPECT_GT(repeats, 100);
}

TEST(Simd, NormalMapIsBitIdenticalToThePlainLoopOnEveryPath) {
  RestoreAuto restore;
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{640, 480}, {37, 11}, {3, 3}, {9, 2}, {2, 9}}) {
    // A bumpy slanted surface with holes and depth steps, back-projected.
    std::mt19937 rng(unsigned(w * 31 + h));
    std::uniform_real_distribution<float> unit(0.0f, 1.0f);
    DepthImage depth(w, h);
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) {
        const float r = unit(rng);
        depth(u, v) = r < 0.05f ? 0.0f : 1.0f + 0.002f * float(u) + 0.01f * unit(rng) + (r > 0.97f ? 0.3f : 0.0f);
      }
    PinholeCamera cam;
    cam.width = w, cam.height = h, cam.fx = cam.fy = 500, cam.cx = w / 2.0, cam.cy = h / 2.0;
    const VertexMap vertices = computeVertexMap(depth, cam);
    const NormalMap want = computeNormalMapReference(vertices, 0.04f);
    std::size_t valid = 0;
    for (std::size_t i = 0; i < want.size(); ++i) valid += validNormal(want[i]);
    if (w > 100) EXPECT_GT(valid, want.size() / 2);
    std::vector<simd::Path> paths = vectorPaths();
    paths.insert(paths.begin(), simd::Path::Scalar);
    for (simd::Path p : paths) {
      simd::setPath(p);
      const NormalMap got = computeNormalMap(vertices, 0.04f);
      ASSERT_EQ(got.size(), want.size());
      for (std::size_t i = 0; i < want.size(); ++i)
        ASSERT_EQ(std::memcmp(got[i].data(), want[i].data(), sizeof(Eigen::Vector3f)), 0)
            << simd::pathName(p) << " " << w << "x" << h << " pixel " << i << ": " << got[i].transpose() << " vs "
            << want[i].transpose();
    }
  }
}

TEST(Simd, StridedVertexAndNormalRowsAreBitIdenticalOnEveryPath) {
  // A bumpy slanted surface with holes (0, NaN) and depth steps; every row (the border ones take the scalar loop),
  // strides 1-3, widths with and without a scalar tail.
  RestoreAuto restore;
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{640, 12}, {37, 9}, {5, 4}}) {
    std::mt19937 rng{unsigned(w * 7 + h)};
    std::uniform_real_distribution<float> unit(0.0f, 1.0f);
    std::vector<float> depth(std::size_t(w) * h);
    for (int i = 0; i < w * h; ++i) {
      const float r = unit(rng);
      depth[std::size_t(i)] = r < 0.05f   ? 0.0f
                              : r < 0.07f ? std::numeric_limits<float>::quiet_NaN()
                                          : 1.0f + 0.002f * float(i % w) + 0.01f * unit(rng) + (r > 0.95f ? 0.3f : 0.0f);
    }
    const preprocess_kernels::BackProjection p{1.0f / 500.0f, 1.0f / 510.0f, w / 2.0f, h / 2.0f};
    for (const int stride : {1, 2, 3}) {
      std::vector<float> want_v(3 * std::size_t(w), -5.0f), want_n(want_v), got_v(want_v), got_n(want_v);
      std::size_t normals = 0;
      std::vector<simd::Path> paths = vectorPaths();
      paths.push_back(simd::Path::Scalar);
      for (int v = 0; v < h; ++v) {
        std::fill(want_v.begin(), want_v.end(), -5.0f), std::fill(want_n.begin(), want_n.end(), -5.0f);
        preprocess_kernels::stridedVertexNormalRowScalar(depth.data(), w, h, v, stride, p, 0.04f, want_v.data(),
                                                         want_n.data());
        for (int u = 0; u < w; u += stride) normals += want_n[3 * std::size_t(u) + 2] != 0.0f;
        for (simd::Path path : paths) {
          simd::setPath(path);
          std::fill(got_v.begin(), got_v.end(), -5.0f), std::fill(got_n.begin(), got_n.end(), -5.0f);
          preprocess_kernels::stridedVertexNormalRow(depth.data(), w, h, v, stride, p, 0.04f, got_v.data(), got_n.data());
          const std::string where = std::string(simd::pathName(path)) + " " + std::to_string(w) + "x" +
                                    std::to_string(h) + " stride " + std::to_string(stride) + " row " + std::to_string(v);
          ASSERT_EQ(std::memcmp(got_v.data(), want_v.data(), got_v.size() * sizeof(float)), 0) << where;
          ASSERT_EQ(std::memcmp(got_n.data(), want_n.data(), got_n.size() * sizeof(float)), 0) << where;
        }
      }
      if (w > 100) {
        EXPECT_GT(normals, std::size_t(w) * h / stride / stride / 3) << "stride " << stride;
      }
    }
  }
}

TEST(Simd, DepthDownsamplingAndLumaRowsAreBitIdenticalOnEveryPath) {
  // Blocks of every kind: all valid, holes (0, NaN, -1), a depth step beyond the jump, +inf; odd widths leave a
  // scalar tail. The luma of random pixels (every byte value reaches each channel).
  RestoreAuto restore;
  for (const int w_out : {320, 37, 5, 1}) {
    std::mt19937 rng{unsigned(w_out)};
    std::uniform_real_distribution<float> unit(0.0f, 1.0f);
    std::vector<float> r0(2 * std::size_t(w_out)), r1(r0.size());
    const auto pick = [&] {
      const float r = unit(rng);
      if (r < 0.08f) return 0.0f;
      if (r < 0.10f) return std::numeric_limits<float>::quiet_NaN();
      if (r < 0.11f) return -1.0f;
      if (r < 0.12f) return std::numeric_limits<float>::infinity();
      return 1.0f + 0.01f * unit(rng) + (r > 0.9f ? 0.5f : 0.0f);
    };
    for (std::size_t i = 0; i < r0.size(); ++i) r0[i] = pick(), r1[i] = pick();
    std::vector<float> want(static_cast<std::size_t>(w_out)), got(want.size());
    preprocess_kernels::downsampleRowScalar(r0.data(), r1.data(), w_out, 0.05f, want.data());
    std::vector<std::uint8_t> rgb(3 * std::size_t(w_out) * 2);
    for (auto& b : rgb) b = std::uint8_t(rng());
    std::vector<float> grey_want(2 * std::size_t(w_out)), grey_got(grey_want.size());
    preprocess_kernels::greyRowScalar(rgb.data(), 2 * w_out, grey_want.data());
    for (int u = 0; u < 2 * w_out; ++u) {  // the twin is greyValue
      const std::uint8_t* c = rgb.data() + 3 * u;
      ASSERT_EQ(grey_want[u], greyValue(Rgb8{c[0], c[1], c[2]}));
    }
    std::vector<simd::Path> paths = vectorPaths();
    paths.push_back(simd::Path::Scalar);
    for (simd::Path p : paths) {
      simd::setPath(p);
      std::fill(got.begin(), got.end(), -7.0f);
      preprocess_kernels::downsampleRow(r0.data(), r1.data(), w_out, 0.05f, got.data());
      ASSERT_EQ(std::memcmp(got.data(), want.data(), got.size() * sizeof(float)), 0) << simd::pathName(p) << " w " << w_out;
      preprocess_kernels::greyRow(rgb.data(), 2 * w_out, grey_got.data());
      ASSERT_EQ(std::memcmp(grey_got.data(), grey_want.data(), grey_got.size() * sizeof(float)), 0)
          << simd::pathName(p) << " w " << w_out;
    }
  }
}

namespace {

/// Frames 0 and 2 of the synthetic room as pyramids (with their luma), and T_target_source a little off the truth.
struct RoomPyramids {
  FramePyramid source, target;
  Eigen::Isometry3d T;
};
RoomPyramids roomPyramids() {
  synth::SynthOptions so;
  so.frames = 3;
  const synth::Generator gen(so);
  const PinholeCamera cam = gen.sensor().camera;
  const PyramidOptions po;
  const RgbdFrame f0 = gen.render(0), f2 = gen.render(2);
  RoomPyramids p{buildFramePyramid(f0.depth, cam, po), buildFramePyramid(f2.depth, cam, po), {}};
  addIntensityPyramid(p.source, greyImage(f0.colour));
  addIntensityPyramid(p.target, greyImage(f2.colour));
  p.T = gen.groundTruth()[2].T_world_cam.inverse() * gen.groundTruth()[0].T_world_cam *
        Eigen::Isometry3d(Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitY()));
  return p;
}

}  // namespace

TEST(Simd, ProjectiveIcpRowSumsMatchTheScalarLoopOnEveryPath) {
  RestoreAuto restore;
  const auto [source, target, T] = roomPyramids();
  const auto view = [](const PyramidLevel& l) {
    icp_kernels::LevelView v;
    v.vertices = l.vertices.data()->data(), v.normals = l.normals.data()->data();
    v.w = l.vertices.width(), v.h = l.vertices.height();
    v.fx = float(l.camera.fx), v.fy = float(l.camera.fy), v.cx = float(l.camera.cx), v.cy = float(l.camera.cy);
    return v;
  };
  for (const float depth_power : {0.0f, 2.0f, 3.0f})  // the powers with a vector path (others run the scalar loop)
  for (int level = 0; level < 3; ++level)
    for (const int stride : {1, 3}) {
      icp_kernels::PairGates g;
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) g.R[3 * i + j] = float(T.linear()(i, j));
        g.t[i] = float(T.translation()[i]);
      }
      g.max_d2 = 0.05f * 0.05f, g.min_cos = std::cos(0.5f), g.huber = 0.01f, g.depth_power = depth_power;
      const icp_kernels::LevelView src = view(source.levels[level]), dst = view(target.levels[level]);
      std::vector<icp_kernels::Pair> want_pairs(std::size_t(src.w)), got_pairs(std::size_t(src.w));
      std::vector<simd::Path> paths = vectorPaths();
      paths.push_back(simd::Path::Scalar);
      int total_pairs = 0;
      for (int v = 0; v < src.h; v += 5) {
        icp_kernels::RowSums want;
        int n_want = 0;
        icp_kernels::accumulateRowScalar(src, dst, g, v, stride, want, want_pairs.data(), &n_want);
        total_pairs += n_want;
        for (simd::Path p : paths) {
          simd::setPath(p);
          icp_kernels::RowSums got;
          int n_got = 0;
          icp_kernels::accumulateRow(src, dst, g, v, stride, got, got_pairs.data(), &n_got);
          const std::string where = std::string(simd::pathName(p)) + " power " + std::to_string(depth_power) +
                                    " level " + std::to_string(level) + " stride " +
                                    std::to_string(stride) + " row " + std::to_string(v);
          // Fused multiply-adds may move a pair across a gate only when it lies on it to float rounding.
          ASSERT_LE(std::abs(got.count - want.count), 1) << where;
          ASSERT_EQ(got.valid, want.valid) << where;
          ASSERT_EQ(n_got, got.count) << where;
          if (got.count != want.count) continue;
          for (int k = 0; k < n_got; ++k) {
            ASSERT_EQ(got_pairs[k].u, want_pairs[k].u) << where;
            for (int c = 0; c < 3; ++c) ASSERT_NEAR(got_pairs[k].q[c], want_pairs[k].q[c], 1e-5f) << where;
          }
          const auto close = [&](float a, float b) { return std::abs(a - b) <= 1e-4f * (1.0f + std::abs(b)) * 10.0f; };
          for (int i = 0; i < 21; ++i) ASSERT_TRUE(close(got.JtJ[i], want.JtJ[i])) << where << " JtJ " << i << ": " << got.JtJ[i] << " vs " << want.JtJ[i];
          for (int i = 0; i < 6; ++i) ASSERT_TRUE(close(got.Jtr[i], want.Jtr[i])) << where << " Jtr " << i << ": " << got.Jtr[i] << " vs " << want.Jtr[i];
          ASSERT_TRUE(close(got.r2, want.r2)) << where;
          ASSERT_TRUE(close(got.e2, want.e2)) << where;
          // The source as planes (LevelView::packed): the same values in the same lanes, so the same bits.
          icp_kernels::LevelView planar = src;
          const int rows = v / stride + 1;
          std::vector<float> planes(std::size_t(rows) * 6 * std::size_t(icp_kernels::packedPitch(src.w, stride)));
          icp_kernels::packSourceRows(src, stride, 0, rows, planes.data());
          planar.packed = planes.data();
          planar.packed_pitch = icp_kernels::packedPitch(src.w, stride), planar.packed_stride = stride;
          icp_kernels::RowSums from_planes;
          int n_planes = 0;
          icp_kernels::accumulateRow(planar, dst, g, v, stride, from_planes, got_pairs.data(), &n_planes);
          ASSERT_EQ(n_planes, n_got) << where;
          ASSERT_EQ(from_planes.valid, got.valid) << where;
          ASSERT_EQ(0, std::memcmp(from_planes.JtJ, got.JtJ, sizeof(got.JtJ))) << where;
          ASSERT_EQ(0, std::memcmp(from_planes.Jtr, got.Jtr, sizeof(got.Jtr))) << where;
          ASSERT_EQ(from_planes.r2, got.r2) << where;
          ASSERT_EQ(from_planes.e2, got.e2) << where;
        }
        simd::setPath(simd::Path::Auto);
      }
      EXPECT_GT(total_pairs, level == 2 ? 100 : 1000) << "level " << level;
    }
}

TEST(Simd, PhotometricRowSumsMatchTheScalarLoopOnEveryPath) {
  // The geometric pairs of a moved view of the textured room, each with its luma against the target's: the
  // vector kernel must add the same rows (gathers of the bilinear cell, its depth test, the Huber weight).
  RestoreAuto restore;
  const auto [source, target, T] = roomPyramids();
  for (int level = 0; level < 2; ++level) {
    const PyramidLevel& src = source.levels[level];
    const PyramidLevel& dst = target.levels[level];
    icp_kernels::IntensityView t;
    t.intensity = dst.intensity.data(), t.depth = dst.depth.data();
    t.w = dst.intensity.width(), t.h = dst.intensity.height();
    t.fx = float(dst.camera.fx), t.fy = float(dst.camera.fy), t.cx = float(dst.camera.cx), t.cy = float(dst.camera.cy);
    ASSERT_EQ(dst.depth.width(), t.w);
    // Pairs: every source pixel with a vertex, moved into the target (some leave its image or its surface),
    // and a few made by hand near the image's limits. Fused multiply-adds may move a projection across a cell
    // face (another gradient) when it lies on one to float rounding: such pairs are left out.
    const auto on_face = [&](const Eigen::Vector3f& q) {
      const float u = t.fx * q.x() / q.z() + t.cx, v = t.fy * q.y() / q.z() + t.cy;
      return std::abs(u - std::round(u)) < 1e-3f || std::abs(v - std::round(v)) < 1e-3f;
    };
    std::vector<icp_kernels::Pair> pairs;
    int row = src.vertices.height() / 2;
    for (int u = 0; u < src.vertices.width(); ++u) {
      const Eigen::Vector3f& p = src.vertices(u, row);
      if (!(p.z() > 0.0f)) continue;
      const Eigen::Vector3f q = T.cast<float>() * p;
      if (q.z() > 0.0f && on_face(q)) continue;
      pairs.push_back({u, {q.x(), q.y(), q.z()}});
    }
    const float z = 1.5f;
    for (const auto& [pu, pv] : std::vector<std::pair<float, float>>{{0.25f, 0.25f}, {float(t.w) - 1.25f, 3.5f}, {float(t.w) - 1.01f, float(t.h) - 1.01f}, {-0.25f, 5.5f}, {float(t.w) - 0.75f, 5.5f}})
      pairs.push_back({1, {(pu - t.cx) / t.fx * z, (pv - t.cy) / t.fy * z, z}});
    pairs.push_back({2, {0.1f, 0.1f, -1.0f}});
    ASSERT_GT(pairs.size(), std::size_t(level == 0 ? 300 : 150));
    for (const float huber : {0.0f, 0.05f})
      for (const int n : {int(pairs.size()), 5, 1}) {
        icp_kernels::RowSums want;
        icp_kernels::photometricRowScalar(t, src.intensity.row(row), pairs.data() + (pairs.size() - n), n, 0.05f, huber, want);
        std::vector<simd::Path> paths = vectorPaths();
        paths.push_back(simd::Path::Scalar);
        for (simd::Path p : paths) {
          simd::setPath(p);
          icp_kernels::RowSums got;
          icp_kernels::photometricRow(t, src.intensity.row(row), pairs.data() + (pairs.size() - n), n, 0.05f, huber, got);
          const std::string where = std::string(simd::pathName(p)) + " level " + std::to_string(level) + " huber " +
                                    std::to_string(huber) + " n " + std::to_string(n);
          const auto close = [&](float a, float b) { return std::abs(a - b) <= 1e-4f * (1.0f + std::abs(b)) * 10.0f; };
          for (int i = 0; i < 21; ++i) ASSERT_TRUE(close(got.JtJ[i], want.JtJ[i])) << where << " JtJ " << i << ": " << got.JtJ[i] << " vs " << want.JtJ[i];
          for (int i = 0; i < 6; ++i) ASSERT_TRUE(close(got.Jtr[i], want.Jtr[i])) << where << " Jtr " << i << ": " << got.Jtr[i] << " vs " << want.Jtr[i];
          EXPECT_EQ(got.count, 0) << where;  // counted by the geometric term
        }
        if (n == int(pairs.size())) EXPECT_GT(want.JtJ[0], 0.0f);
      }
    simd::setPath(simd::Path::Auto);
  }
}

TEST(Simd, BilateralFilterWithFoldedClippingIsBitIdenticalOnEveryPath) {
  RestoreAuto restore;
  PyramidOptions po;
  po.levels = 1;
  // Sizes around the vector paths' limits (w < N + 2 is scalar; 16, 8 and 4 lanes) and the filter's bands of 16
  // rows (a band's first row weighs its pairs with the row above itself).
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{
           {640, 480}, {37, 11}, {3, 3}, {1, 5}, {18, 17}, {19, 33}, {10, 16}, {6, 2}, {64, 1}, {33, 49}}) {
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

namespace {
/// Undistortion of a W x H image on every path against the per-pixel formulas with the standard library's
/// rounding; `edit` may move map entries first.
void checkUndistortionOnEveryPath(int W, int H, const std::function<void(UndistortMap&)>& edit) {
  SCOPED_TRACE(std::to_string(W) + "x" + std::to_string(H));
  RestoreAuto restore;
  PinholeCamera cam;
  cam.width = W, cam.height = H, cam.fx = 0.8 * W, cam.fy = 0.8 * W, cam.cx = 0.5 * W + 0.3, cam.cy = 0.5 * H + 0.1;
  cam.distortion = {0.26, -0.95, -0.005, 0.002, 1.16};  // fr1-like, strong
  UndistortMap map = makeUndistortMap(cam);
  edit(map);
  const DepthImage raw = randomDepth(W, H, 5);
  ColourImage colour(W, H);
  for (std::size_t i = 0; i < colour.size(); ++i)
    colour[i] = {std::uint8_t(i * 7), std::uint8_t(i * 13 + 5), std::uint8_t(255 - i % 256)};
  // The per-pixel formulas with the standard library's rounding (the references of the resampling).
  DepthImage want_depth(W, H);
  ColourImage want_colour(W, H);
  int outside = 0;
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      const std::size_t i = std::size_t(v) * W + u;
      const float mu = map.map_u[i], mv = map.map_v[i];
      const long su = std::lround(mu), sv = std::lround(mv);
      want_depth[i] = raw.inside(int(su), int(sv)) ? raw(int(su), int(sv)) : 0.0f;
      const int x0 = int(std::floor(mu)), y0 = int(std::floor(mv));
      if (x0 < 0 || y0 < 0 || x0 + 1 >= W || y0 + 1 >= H) {
        ++outside;
        continue;
      }
      const float ax = mu - float(x0), ay = mv - float(y0);
      auto mix = [&](auto ch) {
        const float top = (1 - ax) * ch(colour(x0, y0)) + ax * ch(colour(x0 + 1, y0));
        const float bottom = (1 - ax) * ch(colour(x0, y0 + 1)) + ax * ch(colour(x0 + 1, y0 + 1));
        return std::uint8_t((1 - ay) * top + ay * bottom + 0.5f);
      };
      want_colour[i] = Rgb8{mix([](Rgb8 p) { return float(p.r); }), mix([](Rgb8 p) { return float(p.g); }),
                            mix([](Rgb8 p) { return float(p.b); })};
    }
  if (H > 1) EXPECT_GT(outside, 0);  // the distortion pulls some ideal pixels outside the raw image
  std::vector<simd::Path> paths = vectorPaths();
  paths.insert(paths.begin(), simd::Path::Scalar);
  for (simd::Path path : paths) {
    simd::setPath(path);
    SCOPED_TRACE(simd::simdReport()["kernels"]["core.undistort"].get<std::string>());
    DepthImage d_both;
    ColourImage c_both;
    undistortInto(raw, colour, map, d_both, c_both);
    const DepthImage d = undistortDepth(raw, map);
    const ColourImage c = undistortColour(colour, map);
    for (std::size_t i = 0; i < d.size(); ++i) {
      ASSERT_EQ(std::memcmp(&d[i], &want_depth[i], 4), 0) << i;
      ASSERT_EQ(std::memcmp(&d_both[i], &want_depth[i], 4), 0) << i;
      ASSERT_EQ(c[i], want_colour[i]) << i;
      ASSERT_EQ(c_both[i], want_colour[i]) << i;
    }
  }
}
}  // namespace

TEST(Simd, UndistortionEqualsThePerPixelRoundingOnEveryPath) {
  // A width that is no multiple of any vector length (row tails), and a last pixel whose cell has the source's
  // last pixel as its bottom-right corner (the vector read of that pixel must not pass the buffer's end).
  const auto bottom_right_cell = [](UndistortMap& map, std::size_t i) {
    map.map_u[i] = float(map.width - 2) + 0.75f, map.map_v[i] = float(map.height - 2) + 0.25f;
  };
  checkUndistortionOnEveryPath(163, 121, [&](UndistortMap& map) {
    bottom_right_cell(map, map.map_u.size() - 1);                     // a row tail (scalar)
    bottom_right_cell(map, std::size_t(map.height - 1) * map.width);  // a row's first lane (vector)
    // Exact halves (the rounding's ties), negative coordinates and far-away ones.
    map.map_u[5] = 3.5f, map.map_v[5] = 2.5f;
    map.map_u[6] = -0.5f, map.map_v[6] = 4.0f;
    map.map_u[7] = -0.49f, map.map_v[7] = 0.3f;
    map.map_u[8] = 1e6f, map.map_v[8] = -1e6f;
  });
  // Rows shorter than the prefetch distance, a single row and a single column (every pixel outside a cell).
  checkUndistortionOnEveryPath(37, 1, [](UndistortMap&) {});
  checkUndistortionOnEveryPath(1, 9, [](UndistortMap&) {});
  checkUndistortionOnEveryPath(21, 2, [&](UndistortMap& map) { bottom_right_cell(map, 21); });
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

// The PNG reader's Sub filter (io/png_filters.h) against its scalar twin: every pixel size, lengths around the
// 16-byte vectors, random bytes (the adds wrap).
TEST(Simd, PngSubFilterEqualsTheScalarLoopOnEveryPath) {
  RestoreAuto restore;
  std::mt19937 rng(11);
  std::vector<simd::Path> paths = vectorPaths();
  paths.push_back(simd::Path::Scalar);
  for (std::size_t bpp = 1; bpp <= 4; ++bpp)
    for (std::size_t pixels : {0, 1, 2, 5, 6, 7, 8, 11, 16, 17, 31, 33, 100, 640}) {
      const std::size_t n = pixels * bpp;
      std::vector<std::uint8_t> filtered(n);
      for (auto& b : filtered) b = std::uint8_t(rng());
      std::vector<std::uint8_t> want = filtered;
      png_filters::unfilterSubScalar(want.data(), n, bpp);
      for (simd::Path p : paths) {
        simd::setPath(p);
        std::vector<std::uint8_t> got = filtered;
        png_filters::unfilterSub(got.data(), n, bpp);
        ASSERT_EQ(got, want) << simd::pathName(p) << " bpp " << bpp << " pixels " << pixels;
      }
    }
}

// The depth contours' Sobel step (odometry/contour_kernels.h) against its scalar body, bit for bit: the
// synthetic room's depth with holes punched into it (zeros, NaNs, negative values: the pixels beside them take
// the scalar march), and widths around the vector lengths (borders, tails).
TEST(Simd, ContourGradientRowsAreBitIdenticalToTheScalarBodyOnEveryPath) {
  RestoreAuto restore;
  synth::SynthOptions so;
  so.frames = 1;
  const synth::Generator gen(so);
  const DepthImage room = gen.renderAt(gen.groundTruth()[0].T_world_cam).depth;
  std::mt19937 rng(5);
  std::vector<simd::Path> paths = vectorPaths();
  paths.push_back(simd::Path::Scalar);
  std::size_t edges = 0, beside_holes = 0;
  for (const int W : {room.width(), 37, 18, 17, 9, 3}) {
    const int H = W == room.width() ? room.height() : 24;
    std::vector<float> depth(std::size_t(W) * H);
    for (int v = 0; v < H; ++v)
      for (int u = 0; u < W; ++u) depth[std::size_t(v) * W + u] = room(u * room.width() / W, v * room.height() / H);
    std::uniform_int_distribution<std::size_t> at(0, depth.size() - 1);
    for (int hole = 0; hole < int(depth.size() / 50); ++hole) {
      const float bad[3] = {0.0f, std::numeric_limits<float>::quiet_NaN(), -1.0f};
      depth[at(rng)] = bad[hole % 3];
    }
    const contour_kernels::GradientImage g{depth.data(), W, H, 0.04f};
    std::vector<std::uint8_t> want(W), got(W);
    std::vector<float> want_t(2 * std::size_t(W)), got_t(want_t.size());
    for (int v = 0; v < H; ++v) {
      contour_kernels::edgeRowScalar(g, v, want.data(), want_t.data());
      for (int u = 1; u + 1 < W && v >= 1 && v + 1 < H; ++u) {
        edges += want[u];
        bool hole = false;
        for (int dv = -1; dv <= 1; ++dv)
          for (int du = -1; du <= 1; ++du) hole = hole || !(depth[std::size_t(v + dv) * W + u + du] > 0.0f);
        beside_holes += hole && want[u];
      }
      for (simd::Path p : paths) {
        simd::setPath(p);
        std::fill(got.begin(), got.end(), std::uint8_t(7));
        std::fill(got_t.begin(), got_t.end(), -3.0f);
        contour_kernels::edgeRow(g, v, got.data(), got_t.data());
        ASSERT_EQ(got, want) << simd::pathName(p) << " width " << W << " row " << v;
        ASSERT_EQ(std::memcmp(got_t.data(), want_t.data(), got_t.size() * sizeof(float)), 0)
            << simd::pathName(p) << " width " << W << " row " << v;
      }
    }
  }
  // Not vacuous: the room has depth steps, and some of them border a hole (the scalar march inside the vector row).
  EXPECT_GT(edges, 2000u);
  EXPECT_GT(beside_holes, 20u);
}
