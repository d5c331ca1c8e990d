// Sub-map pieces: the motion limits, the voxel grid against a brute-force average, the point-cloud model.
#include <gtest/gtest.h>

#include <map>
#include <set>
#include <random>
#include <tuple>

#include "rgbdslam/backend/submap.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"

using namespace rgbdslam;

TEST(Submap, LimitsOnTranslationOrRotation) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(0.2, 0.2, 0.0);  // 0.283 m
  EXPECT_FALSE(submapLimitReached(T, 0.3, M_PI / 2));
  T.translation() = Eigen::Vector3d(0.25, 0.2, 0.0);  // 0.32 m
  EXPECT_TRUE(submapLimitReached(T, 0.3, M_PI / 2));
  T = Eigen::Isometry3d::Identity();
  T.linear() = so3::exp(Eigen::Vector3d(0, 0.0, 1.5));
  EXPECT_FALSE(submapLimitReached(T, 0.3, M_PI / 2));
  T.linear() = so3::exp(Eigen::Vector3d(0, 0.0, 1.6));
  EXPECT_TRUE(submapLimitReached(T, 0.3, M_PI / 2));
}

TEST(Submap, VoxelDownsampleMatchesBruteForceMeans) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-0.5f, 0.5f);
  PointCloud cloud;
  for (int i = 0; i < 5000; ++i) {
    cloud.points.emplace_back(u(rng), u(rng), u(rng));
    cloud.colours.push_back({std::uint8_t(i % 256), 10, 200});
  }
  const double voxel = 0.1;
  const PointCloud down = voxelDownsample(cloud, voxel);
  std::map<std::tuple<int, int, int>, std::pair<Eigen::Vector3d, int>> brute;
  for (const auto& p : cloud.points) {
    auto& [sum, n] = brute[{int(std::floor(p.x() / voxel)), int(std::floor(p.y() / voxel)),
                            int(std::floor(p.z() / voxel))}];
    if (n == 0) sum.setZero();
    sum += p.cast<double>();
    ++n;
  }
  ASSERT_EQ(down.points.size(), brute.size());
  ASSERT_EQ(down.colours.size(), down.points.size());
  // Cells come out in the order of their first point.
  std::vector<std::tuple<int, int, int>> first_seen;
  std::set<std::tuple<int, int, int>> seen;
  for (const auto& p : cloud.points) {
    const auto key = std::tuple{int(std::floor(p.x() / voxel)), int(std::floor(p.y() / voxel)),
                                int(std::floor(p.z() / voxel))};
    if (seen.insert(key).second) first_seen.push_back(key);
  }
  for (std::size_t k = 0; k < down.points.size(); ++k) {
    const auto& p = down.points[k];
    const auto key = std::tuple{int(std::floor(p.x() / voxel)), int(std::floor(p.y() / voxel)),
                                int(std::floor(p.z() / voxel))};
    EXPECT_EQ(key, first_seen[k]) << k;
    ASSERT_TRUE(brute.count(key));
    const auto& [sum, n] = brute.at(key);
    EXPECT_LT((p.cast<double>() - sum / n).norm(), 1e-6);
  }
  EXPECT_THROW(voxelDownsample(cloud, 0.0), Error);
}

TEST(Submap, PointCloudModelFusesAPlaneIntoOneLayer) {
  PinholeCamera cam;
  cam.width = 64;
  cam.height = 48;
  cam.fx = cam.fy = 50;
  cam.cx = 31.5;
  cam.cy = 23.5;
  RgbdFrame frame;
  frame.depth = DepthImage(64, 48, 1.01f);  // mid-voxel, away from a voxel boundary
  frame.colour = ColourImage(64, 48, Rgb8{200, 100, 50});
  PointCloudModelOptions o;
  o.voxel_size = 0.02;
  o.stride = 1;
  PointCloudSubmapModel model(cam, o);
  // The same wall seen from two poses 5 cm apart: the points fall into the same voxel layer (z = 1.01 in the map).
  model.integrate(frame, Eigen::Isometry3d::Identity());
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation().z() = -0.005;
  frame.depth.fill(1.015f);
  model.integrate(frame, T);
  Eigen::Isometry3d T_world = Eigen::Isometry3d::Identity();
  T_world.translation() = Eigen::Vector3d(1, 2, 3);
  PointCloud out;
  model.appendCloud(T_world, out);
  ASSERT_FALSE(out.points.empty());
  ASSERT_EQ(out.colours.size(), out.points.size());
  for (std::size_t i = 0; i < out.points.size(); ++i) {
    EXPECT_NEAR(out.points[i].z(), 4.01, 1e-4);
    EXPECT_EQ(out.colours[i].r, 200);
  }
  // About the plane's footprint (1.28 m x 0.96 m) in 2 cm voxels, once, not twice.
  EXPECT_NEAR(double(out.points.size()), 64.0 * 48.0, 64.0 * 48.0 * 0.25);
  EXPECT_GT(model.memoryBytes(), 0u);
}
