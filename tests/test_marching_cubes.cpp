// Marching cubes on an analytic sphere written straight into the volume's blocks.
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "rgbdslam/mapping/marching_cubes.h"
#include "rgbdslam/mapping/tsdf_volume.h"

using namespace rgbdslam;

TEST(MarchingCubes, EveryCaseIsClosedWhereTheCubeIsCut) {
  // Each crossing edge is used by the triangles of its case, and no case uses an edge without a crossing.
  const auto& cases = mc::cubeCases();
  EXPECT_EQ(cases[0].triangle_count, 0);
  EXPECT_EQ(cases[255].triangle_count, 0);
  EXPECT_EQ(cases[1].triangle_count, 1);
  for (int mask = 1; mask < 255; ++mask) {
    std::array<int, 12> uses{};
    for (int t = 0; t < cases[mask].triangle_count * 3; ++t) ++uses[cases[mask].edges[t]];
    for (int e = 0; e < 12; ++e) {
      const bool crosses = ((mask >> mc::kEdgeCorners[e][0]) & 1) != ((mask >> mc::kEdgeCorners[e][1]) & 1);
      EXPECT_EQ(uses[e] > 0, crosses) << "mask " << mask << " edge " << e;
    }
  }
}

TEST(MarchingCubes, AnalyticSphereGivesAClosedOutwardMeshOnTheSphere) {
  TsdfOptions options;
  options.voxel_size = 0.01f;
  options.truncation = 0.04f;
  TsdfVolume volume(options);
  const Eigen::Vector3f centre(0.053f, -0.031f, 0.022f);
  const float radius = 0.25f, mu = options.truncation, vs = options.voxel_size;
  const float bs = volume.blockSize();
  for (int bz = -6; bz <= 6; ++bz)
    for (int by = -6; by <= 6; ++by)
      for (int bx = -6; bx <= 6; ++bx) {
        const BlockCoord b(bx, by, bz);
        const Eigen::Vector3f block_centre = (b.cast<float>() + Eigen::Vector3f::Constant(0.5f)) * bs;
        if (std::abs((block_centre - centre).norm() - radius) > bs + mu) continue;
        VoxelBlock& block = volume.activateBlock(b);
        for (int z = 0; z < kBlockSide; ++z)
          for (int y = 0; y < kBlockSide; ++y)
            for (int x = 0; x < kBlockSide; ++x) {
              const Eigen::Vector3f p = (b * kBlockSide + BlockCoord(x, y, z)).cast<float>() * vs;
              Voxel& v = block.voxels[VoxelBlock::index(x, y, z)];
              v.tsdf = std::clamp(((p - centre).norm() - radius) / mu, -1.0f, 1.0f);
              v.weight = 1;
              v.colour = Rgb8{10, 200, 30};
            }
      }
  const TriangleMesh mesh = volume.extractMesh();
  ASSERT_GT(mesh.triangles.size(), 1000u);
  double max_error = 0;
  for (const auto& v : mesh.vertices) max_error = std::max(max_error, double(std::abs((v - centre).norm() - radius)));
  // Linear interpolation along an edge of a sphere's distance field errs by about h^2 / (8 r) = 0.05 mm.
  EXPECT_LT(max_error, 2e-4);
  // Closed and consistently oriented: every directed edge once, its reverse once.
  std::map<std::pair<int, int>, int> directed;
  for (const auto& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) ++directed[{t[k], t[(k + 1) % 3]}];
  for (const auto& [edge, count] : directed) {
    ASSERT_EQ(count, 1);
    ASSERT_EQ(directed.count({edge.second, edge.first}), 1u) << "open edge";
  }
  // Euler characteristic of a sphere: V - E + F = 2.
  const long V = long(mesh.vertices.size()), E = long(directed.size()) / 2, F = long(mesh.triangles.size());
  EXPECT_EQ(V - E + F, 2);
  // Outward normals: the signed volume (divergence theorem) is positive and matches 4/3 pi r^3.
  double volume6 = 0;
  for (const auto& t : mesh.triangles)
    volume6 += double((mesh.vertices[t[0]] - centre).dot((mesh.vertices[t[1]] - centre).cross(mesh.vertices[t[2]] - centre)));
  const double enclosed = volume6 / 6.0, exact = 4.0 / 3.0 * M_PI * radius * radius * radius;
  EXPECT_NEAR(enclosed / exact, 1.0, 0.005);
  EXPECT_EQ(mesh.colours.size(), mesh.vertices.size());
  EXPECT_EQ(mesh.colours.front(), (Rgb8{10, 200, 30}));
  // The point cloud carries outward unit normals.
  const PointCloud cloud = volume.extractPointCloud();
  ASSERT_EQ(cloud.points.size(), mesh.vertices.size());
  for (std::size_t i = 0; i < cloud.points.size(); i += 97)
    EXPECT_GT(cloud.normals[i].dot((cloud.points[i] - centre).normalized()), 0.99f);
}
