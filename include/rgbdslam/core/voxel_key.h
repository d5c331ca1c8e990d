#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>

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

}  // namespace rgbdslam
