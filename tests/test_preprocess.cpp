// Depth preprocessing: bilateral filter keeps edges and removes noise, pyramid and normals are exact on planes.
#include <gtest/gtest.h>

#include <random>
#include <utility>

#include "rgbdslam/preprocess/colour.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"
#include "rgbdslam/preprocess/frame_pyramid.h"
#include "scene_fixture.h"

using namespace rgbdslam;

namespace {
// Left half at 1 m, right half at 2 m.
DepthImage stepImage(int w, int h) {
  DepthImage d(w, h);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) d(u, v) = u < w / 2 ? 1.0f : 2.0f;
  return d;
}
}  // namespace

TEST(Bilateral, KeepsDepthEdges) {
  const DepthImage step = stepImage(64, 32);
  const DepthImage f = bilateralFilterDepth(step, {3, 3.0f, 0.03f});
  for (int v = 0; v < 32; ++v) {
    EXPECT_NEAR(f(31, v), 1.0f, 1e-4f);
    EXPECT_NEAR(f(32, v), 2.0f, 1e-4f);
  }
}

TEST(Bilateral, ReducesNoiseAndKeepsHoles) {
  std::mt19937 rng(1);
  std::normal_distribution<float> noise(0.0f, 0.005f);
  DepthImage d(64, 64);
  for (std::size_t i = 0; i < d.size(); ++i) d[i] = 1.5f + noise(rng);
  d(10, 10) = 0.0f;
  const DepthImage f = bilateralFilterDepth(d, {2, 2.0f, 0.03f});
  auto stddev = [](const DepthImage& img) {
    double s = 0, s2 = 0;
    int n = 0;
    for (int v = 5; v < 59; ++v)
      for (int u = 5; u < 59; ++u)
        if (img(u, v) > 0) {
          s += img(u, v);
          s2 += img(u, v) * img(u, v);
          ++n;
        }
    return std::sqrt(s2 / n - (s / n) * (s / n));
  };
  EXPECT_LT(stddev(f), 0.5 * stddev(d));
  EXPECT_EQ(f(10, 10), 0.0f);  // a hole stays a hole
}

TEST(Pyramid, DownsampleDoesNotBlendAcrossEdges) {
  DepthImage d(4, 2);
  d(0, 0) = 1.0f, d(1, 0) = 1.0f, d(0, 1) = 3.0f, d(1, 1) = 1.0f;  // one far outlier in the block
  d(2, 0) = 0.0f, d(3, 0) = 0.0f, d(2, 1) = 0.0f, d(3, 1) = 2.0f;  // one valid pixel
  const DepthImage h = downsampleDepth(d, 0.05f);
  ASSERT_EQ(h.width(), 2);
  EXPECT_FLOAT_EQ(h(0, 0), 1.0f);
  EXPECT_FLOAT_EQ(h(1, 0), 2.0f);
}

TEST(Pyramid, VerticesAndNormalsOfATiltedPlane) {
  const PinholeCamera cam = test::testCamera();
  const Eigen::Vector3d n = Eigen::Vector3d(0.3, -0.2, -1.0).normalized();  // facing the camera
  const test::Plane plane{n, n.dot(Eigen::Vector3d(0, 0, 2.0))};
  const DepthImage depth = test::renderPlanes(cam, Eigen::Isometry3d::Identity(), {plane});
  PyramidOptions options;
  options.bilateral.radius = 0;
  const FramePyramid pyr = buildFramePyramid(depth, cam, options);
  ASSERT_EQ(pyr.levels.size(), 3u);
  for (const auto& level : pyr.levels) {
    int checked = 0;
    for (int v = 2; v < level.depth.height() - 2; v += 7)
      for (int u = 2; u < level.depth.width() - 2; u += 7) {
        const Eigen::Vector3f& p = level.vertices(u, v);
        ASSERT_TRUE(validVertex(p));
        EXPECT_NEAR(n.cast<float>().dot(p), plane.d, 2e-4);  // on the plane
        ASSERT_TRUE(validNormal(level.normals(u, v)));
        EXPECT_GT(level.normals(u, v).dot(n.cast<float>()), 0.99999f);
        ++checked;
      }
    EXPECT_GT(checked, 50);
  }
  EXPECT_EQ(pyr.levels[2].camera.width, 80);
}

TEST(Pyramid, StridedMapsEqualTheFullOnesOnTheirGridAndStayCleanWhenReused) {
  const PinholeCamera cam = test::testCamera();
  const PyramidOptions options;  // the defaults: bilateral radius 1, three levels
  // The box room with the cube (depth edges, holes beyond the clipping range at the far wall's corners) from
  // three poses, with some noise so that the bilateral filter and the jump tests matter.
  const auto frameAt = [&](int k) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(0.1 * k, -0.05 * k, 0.2 * k);
    T.linear() = so3::exp(Eigen::Vector3d(0.05 * k, 0.1 * k, -0.04 * k));
    DepthImage d = test::renderPlanes(cam, T, test::boxRoom(), test::kCubeCentre, test::kCubeHalf);
    std::mt19937 rng{unsigned(k)};
    std::normal_distribution<float> noise(0.0f, 0.003f);
    for (std::size_t i = 0; i < d.size(); ++i)
      if (d[i] > 0.0f) d[i] = i % 97 == 0 ? 0.0f : d[i] + noise(rng);
    return d;
  };
  const std::vector<int> strides{3, 2, 1};
  FramePyramid reused;
  // Frames 0 and 2 (into the same buffers), then 1 against a fresh pyramid: values from an earlier frame must not
  // survive anywhere, on the grid or off it.
  for (int k : {0, 2, 1}) {
    const DepthImage depth = frameAt(k);
    const FramePyramid full = buildFramePyramid(depth, cam, options);
    buildFramePyramidInto(reused, depth, cam, options, strides);
    ASSERT_EQ(reused.levels.size(), full.levels.size());
    for (std::size_t l = 0; l < full.levels.size(); ++l) {
      const PyramidLevel &a = full.levels[l], &b = reused.levels[l];
      ASSERT_EQ(b.map_stride, strides[l]);
      ASSERT_EQ(b.depth.data() == nullptr, a.depth.data() == nullptr);
      for (std::size_t i = 0; i < a.depth.size(); ++i) ASSERT_EQ(a.depth[i], b.depth[i]);
      int on_grid_normals = 0;
      for (int v = 0; v < a.vertices.height(); ++v)
        for (int u = 0; u < a.vertices.width(); ++u) {
          const bool on_grid = u % strides[l] == 0 && v % strides[l] == 0;
          const Eigen::Vector3f zero = Eigen::Vector3f::Zero();
          // Bit for bit: the ICP reads these.
          ASSERT_TRUE(b.vertices(u, v) == (on_grid ? a.vertices(u, v) : zero)) << "level " << l << " at " << u << "," << v;
          ASSERT_TRUE(b.normals(u, v) == (on_grid ? a.normals(u, v) : zero)) << "level " << l << " at " << u << "," << v;
          on_grid_normals += on_grid && validNormal(b.normals(u, v));
        }
      EXPECT_GT(on_grid_normals, 2000 / (1 << (2 * l))) << "level " << l;
    }
  }
}

TEST(Pyramid, RejectsMismatchedCamera) {
  const PinholeCamera cam = test::testCamera();
  EXPECT_THROW(buildFramePyramid(DepthImage(100, 100, 1.0f), cam, {}), Error);
}

// The separable 3x3 mean against its definition: the mean of the window's pixels inside the image.
TEST(Colour, BoxBlur3MatchesTheWindowMean) {
  for (const auto& [w, h] : {std::pair{7, 5}, std::pair{1, 4}, std::pair{3, 1}, std::pair{2, 2}}) {
    GreyImage grey(w, h);
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) grey(u, v) = float((u * 37 + v * 11) % 17) / 16.0f;
    const GreyImage blurred = boxBlur3(grey);
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) {
        double sum = 0.0;
        int count = 0;
        for (int y = v - 1; y <= v + 1; ++y)
          for (int x = u - 1; x <= u + 1; ++x)
            if (x >= 0 && y >= 0 && x < w && y < h) sum += grey(x, y), ++count;
        EXPECT_NEAR(blurred(u, v), sum / count, 1e-6) << w << "x" << h << " at " << u << "," << v;
      }
  }
}
