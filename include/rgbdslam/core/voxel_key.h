#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <vector>

#include "rgbdslam/core/image.h"

namespace rgbdslam {

/// The cell of a regular grid of edge 1 / inv_cell that holds p, packed into one integer: 21 bits per axis,
/// offset so that +-10 km at 1 cm fit (the key of voxel-grid down-sampling).
inline std::uint64_t voxelKey(const Eigen::Vector3d& p, double inv_cell) {
  constexpr std::int64_t kOffset = std::int64_t(1) << 20;
  constexpr std::uint64_t kMask = (std::uint64_t(1) << 21) - 1;
  const auto axis = [&](double x) {
    return std::uint64_t(std::int64_t(std::floor(x * inv_cell)) + kOffset) & kMask;
  };
  return axis(p.x()) | (axis(p.y()) << 21) | (axis(p.z()) << 42);
}

/// One cell of voxel-grid down-sampling: its points summed in double in the order they come, then its mean point,
/// rounded mean colour and renormalised normal sum (zero where the normals cancel).
struct VoxelCellSum {
  Eigen::Vector3d position = Eigen::Vector3d::Zero(), colour = Eigen::Vector3d::Zero(), normal = Eigen::Vector3d::Zero();
  std::uint32_t count = 0;

  void add(const Eigen::Vector3d& p, const Rgb8* c, const Eigen::Vector3f* n) {
    position += p;
    if (c) colour += Eigen::Vector3d(c->r, c->g, c->b);
    if (n) normal += n->cast<double>();
    ++count;
  }
  /// The mean into points, and the colour / normal into colours / normals where given.
  void appendTo(std::vector<Eigen::Vector3f>& points, std::vector<Rgb8>* colours,
                std::vector<Eigen::Vector3f>* normals) const {
    points.push_back((position / double(count)).cast<float>());
    if (colours) {
      const Eigen::Vector3d m = colour / double(count);
      colours->push_back({std::uint8_t(std::lround(m.x())), std::uint8_t(std::lround(m.y())),
                          std::uint8_t(std::lround(m.z()))});
    }
    if (normals) {
      const double len = normal.norm();
      normals->push_back(len > 0 ? Eigen::Vector3f((normal / len).cast<float>()) : Eigen::Vector3f::Zero());
    }
  }
};

}  // namespace rgbdslam
