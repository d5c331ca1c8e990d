#pragma once
// The N function of seed 001 (Sect. 3.3): a Chebyshev (chessboard) distance map of the feature pixels that also
// keeps the coordinates of the nearest feature, computed by a forward and a backward raster scan (Rosenfeld &
// Pfaltz's two-pass chamfer with unit 8-neighbour weights, which is exact for the chessboard metric).
//
// Parallel version (Fig. 2): the image is cut into tiles processed in diagonal wavefronts. The forward mask
// reads the upper-right neighbour, which on a plain tiling lives in the tile to the right of the current
// tile's lower rows (a cyclic dependency the figure glosses over); tiling the skewed coordinates (u + v, v)
// instead turns that neighbour into "above", so every tile needs only its left, upper and upper-left tiles
// and each anti-diagonal of tiles runs in parallel, exactly as the figure's wavefront.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "rgbdslam/core/image.h"

namespace rgbdslam {

struct DistanceMap {
  static constexpr std::int32_t kNone = -1;
  int width = 0, height = 0;
  std::vector<std::int32_t> distance;  ///< Chebyshev distance to the nearest feature pixel (kFar without any)
  std::vector<std::int32_t> nearest;   ///< v * width + u of that feature pixel (kNone without any)
  static constexpr std::int32_t kFar = 1 << 28;
  std::int32_t distanceAt(int u, int v) const { return distance[std::size_t(v) * width + u]; }
  std::int32_t nearestAt(int u, int v) const { return nearest[std::size_t(v) * width + u]; }
};

struct DistanceMapOptions {
  int tile_rows = 64;      ///< tile height in pixels
  int tile_columns = 128;  ///< tile width in skewed columns (u + v)
  bool parallel = true;    ///< false: the plain sequential two scans
};

/// Distance map of the non-zero pixels of `features`.
DistanceMap computeDistanceMap(const Image<std::uint8_t>& features, const DistanceMapOptions& options = {});

/// Brute-force twin: for every pixel the minimum Chebyshev distance over all features (ties: lowest index).
DistanceMap computeDistanceMapBruteForce(const Image<std::uint8_t>& features);

}  // namespace rgbdslam
