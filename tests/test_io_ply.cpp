// PLY: exact round trips of clouds and meshes, the header layout other tools rely on, and errors.
#include <gtest/gtest.h>

#include <limits>

#include <cstring>
#include <filesystem>
#include <fstream>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/image_io.h"
#include "rgbdslam/io/ply.h"
#include "test_util.h"

using namespace rgbdslam;
namespace fs = std::filesystem;

namespace {

using test::errorOf;

PointCloud sampleCloud(std::size_t n, bool colours, bool normals) {
  PointCloud c;
  for (std::size_t i = 0; i < n; ++i) {
    const float t = static_cast<float>(i);
    c.points.emplace_back(0.1f * t, -2.5f + t, 1e-3f * t * t);
    if (colours) c.colours.push_back({static_cast<std::uint8_t>(i), static_cast<std::uint8_t>(255 - i), 7});
    if (normals) c.normals.push_back(Eigen::Vector3f(t, 1.0f, -t).normalized());
  }
  return c;
}

}  // namespace

TEST(Ply, PointCloudRoundTripIsExact) {
  const auto dir = test::tempDir();
  for (bool colours : {false, true})
    for (bool normals : {false, true}) {
      const PointCloud cloud = sampleCloud(50, colours, normals);
      const std::string path = (dir / fmt::format("c{}{}.ply", colours, normals)).string();
      writePly(path, cloud);
      EXPECT_FALSE(fs::exists(path + ".tmp"));
      // 12 bytes xyz + 12 normals + 3 colour per vertex after the header.
      const std::string bytes = readFileBytes(path);
      const std::size_t body = bytes.find("end_header\n") + 11;
      EXPECT_EQ(bytes.size() - body, 50 * (12 + (normals ? 12 : 0) + (colours ? 3 : 0)));
      const PointCloud back = readPlyPoints(path);
      EXPECT_EQ(back.points, cloud.points);
      EXPECT_EQ(back.colours, cloud.colours);
      EXPECT_EQ(back.normals, cloud.normals);
    }
}

TEST(Ply, MeshRoundTripAndHeaderLayout) {
  const auto dir = test::tempDir();
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  mesh.colours = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}, {9, 9, 9}};
  mesh.triangles = {{0, 1, 2}, {0, 3, 1}, {1, 3, 2}};
  const std::string path = (dir / "mesh.ply").string();
  writePly(path, mesh);
  const std::string bytes = readFileBytes(path);
  const std::string header = bytes.substr(0, bytes.find("end_header"));
  EXPECT_EQ(header.rfind("ply\nformat binary_little_endian 1.0\n", 0), 0u);
  for (const char* line : {"element vertex 4\n", "property float x\n", "property uchar red\n", "element face 3\n",
                           "property list uchar int vertex_indices\n"})
    EXPECT_NE(header.find(line), std::string::npos) << line;
  // The last face on disk: count byte 3, then int32 1 3 2.
  std::int32_t last[3];
  std::memcpy(last, bytes.data() + bytes.size() - 12, 12);
  EXPECT_EQ(bytes[bytes.size() - 13], 3);
  EXPECT_EQ(last[0], 1);
  EXPECT_EQ(last[1], 3);
  EXPECT_EQ(last[2], 2);

  const TriangleMesh back = readPlyMesh(path);
  EXPECT_EQ(back.vertices, mesh.vertices);
  EXPECT_EQ(back.colours, mesh.colours);
  EXPECT_EQ(back.triangles, mesh.triangles);
  EXPECT_EQ(readPlyPoints(path).points, mesh.vertices);  // a mesh file read as a cloud gives its vertices
}

TEST(Ply, ReadsOtherScalarTypesAndPolygons) {
  // As Open3D / MeshLab may write: double coordinates, an extra property, a quad face.
  const auto dir = test::tempDir();
  std::string bytes =
      "ply\r\nformat binary_little_endian 1.0\r\nelement vertex 4\r\nproperty double x\r\nproperty double y\r\n"
      "property double z\r\nproperty float quality\r\nelement face 1\r\nproperty list uchar uint vertex_index\r\n"
      "end_header\r\n";
  for (int i = 0; i < 4; ++i) {
    const double xyz[3] = {i * 0.5, -1.0 * i, 2.0};
    const float quality = 0.25f;
    bytes.append(reinterpret_cast<const char*>(xyz), sizeof(xyz));
    bytes.append(reinterpret_cast<const char*>(&quality), sizeof(quality));
  }
  const std::uint32_t quad[4] = {0, 1, 2, 3};
  bytes += '\x04';
  bytes.append(reinterpret_cast<const char*>(quad), sizeof(quad));
  const std::string path = (dir / "other.ply").string();
  writeFileAtomic(path, bytes);
  const TriangleMesh mesh = readPlyMesh(path);
  ASSERT_EQ(mesh.vertices.size(), 4u);
  EXPECT_EQ(mesh.vertices[3], Eigen::Vector3f(1.5f, -3.0f, 2.0f));
  EXPECT_TRUE(mesh.colours.empty());
  ASSERT_EQ(mesh.triangles.size(), 2u);
  EXPECT_EQ(mesh.triangles[0], (std::array<int, 3>{0, 1, 2}));
  EXPECT_EQ(mesh.triangles[1], (std::array<int, 3>{0, 2, 3}));
}

TEST(Ply, BadInputIsAnErrorNamingTheFile) {
  const auto dir = test::tempDir();
  auto path = [&](const char* name) { return (dir / name).string(); };
  PointCloud mismatched = sampleCloud(3, true, false);
  mismatched.colours.pop_back();
  EXPECT_NE(errorOf([&] { writePly(path("mismatch.ply"), mismatched); }).find("mismatch.ply"), std::string::npos);
  EXPECT_FALSE(fs::exists(path("mismatch.ply")));
  TriangleMesh bad_index;
  bad_index.vertices.push_back(Eigen::Vector3f::Zero());
  bad_index.triangles.push_back({0, 0, 1});
  EXPECT_NE(errorOf([&] { writePly(path("index.ply"), bad_index); }).find("index.ply"), std::string::npos);
  EXPECT_NE(errorOf([&] { writePly(path("no_dir/x.ply"), sampleCloud(2, false, false)); }).find("no_dir"),
            std::string::npos);

  EXPECT_NE(errorOf([&] { readPlyPoints(path("missing.ply")); }).find("missing.ply' is missing"), std::string::npos);
  writePly(path("full.ply"), sampleCloud(10, true, true));
  const std::string full = readFileBytes(path("full.ply"));
  writeFileAtomic(path("cut.ply"), full.substr(0, full.size() - 5));
  const std::string cut = errorOf([&] { readPlyPoints(path("cut.ply")); });
  EXPECT_NE(cut.find("cut.ply"), std::string::npos);
  EXPECT_NE(cut.find("truncated"), std::string::npos);
  writeFileAtomic(path("ascii.ply"), "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n");
  EXPECT_NE(errorOf([&] { readPlyPoints(path("ascii.ply")); }).find("ascii.ply"), std::string::npos);
  // A list whose count type is float, with a NaN count (found by fuzz_ply: undefined behaviour before).
  std::string nan_list = "ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
                         "property float z\nelement face 1\nproperty list float int vertex_indices\nend_header\n";
  const float nan = std::numeric_limits<float>::quiet_NaN(), half = 2.5f;
  writeFileAtomic(path("nan_list.ply"), nan_list + std::string(reinterpret_cast<const char*>(&nan), 4));
  EXPECT_NE(errorOf([&] { readPlyMesh(path("nan_list.ply")); }).find("list of length nan"), std::string::npos);
  writeFileAtomic(path("half_list.ply"), nan_list + std::string(reinterpret_cast<const char*>(&half), 4));
  EXPECT_NE(errorOf([&] { readPlyMesh(path("half_list.ply")); }).find("list of length 2.5"), std::string::npos);
  writeFileAtomic(path("text.ply"), "hello");
  EXPECT_NE(errorOf([&] { readPlyPoints(path("text.ply")); }).find("text.ply"), std::string::npos);
}
