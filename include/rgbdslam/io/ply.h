#pragma once
// Binary little-endian PLY for coloured point clouds and triangle meshes.
#include <Eigen/Core>
#include <array>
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

/// Both write atomically (temporary file + rename) and throw Error naming the file on failure.
void writePly(const std::string& path, const PointCloud& cloud);
void writePly(const std::string& path, const TriangleMesh& mesh);
/// Reads what writePly wrote (binary little-endian, float xyz, optional uchar rgb / float normals, int faces).
PointCloud readPlyPoints(const std::string& path);
TriangleMesh readPlyMesh(const std::string& path);

}  // namespace rgbdslam
