#pragma once
// Binary little-endian PLY for coloured point clouds and triangle meshes.
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "rgbdslam/core/image.h"

namespace rgbdslam {

struct PointCloud {
  std::vector<Eigen::Vector3f> points;
  std::vector<Rgb8> colours;           ///< empty or one per point
  std::vector<Eigen::Vector3f> normals;  ///< empty or one per point
};

struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Rgb8> colours;  ///< empty or one per vertex
  std::vector<std::array<int, 3>> triangles;
};

/// The mesh's vertices as a cloud, with their colours and area-weighted vertex normals.
PointCloud meshVertexCloud(const TriangleMesh& mesh);
/// The same, taking the mesh's vertex and colour arrays over instead of copying them (`mesh` is left empty).
PointCloud meshVertexCloud(TriangleMesh&& mesh);

/// Both write atomically (temporary file + rename) and throw Error naming the file on failure.
void writePly(const std::string& path, const PointCloud& cloud);
void writePly(const std::string& path, const TriangleMesh& mesh);
/// A mesh PLY written as it is produced: vertices go straight to the file (after room for the header), triangles
/// to a side file appended at finish(), so neither is held in memory. Same format as writePly(TriangleMesh) with
/// colours; the header's slack is a comment line. Atomic like writePly: the file appears at finish().
class PlyMeshWriter {
 public:
  explicit PlyMeshWriter(std::string path);
  ~PlyMeshWriter();  ///< without finish(): removes the partial files
  PlyMeshWriter(const PlyMeshWriter&) = delete;
  PlyMeshWriter& operator=(const PlyMeshWriter&) = delete;
  std::int32_t addVertex(const Eigen::Vector3f& position, Rgb8 colour);  ///< returns the vertex's index
  void addTriangle(std::int32_t a, std::int32_t b, std::int32_t c);
  void finish();
  std::size_t vertices() const { return vertices_; }
  std::size_t triangles() const { return triangles_; }

 private:
  void put(std::FILE* f, const std::string& name, const void* data, std::size_t bytes);
  std::string path_, tmp_, faces_path_;
  std::FILE* out_ = nullptr;
  std::FILE* faces_ = nullptr;
  std::size_t vertices_ = 0, triangles_ = 0;
};

/// Reads what writePly wrote (binary little-endian, float xyz, optional uchar rgb / float normals, int faces).
PointCloud readPlyPoints(const std::string& path);
TriangleMesh readPlyMesh(const std::string& path);

}  // namespace rgbdslam
