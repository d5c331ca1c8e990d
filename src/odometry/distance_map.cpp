#include "rgbdslam/odometry/distance_map.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstdlib>

#include "odometry/grid_kernels.h"
#include "rgbdslam/core/error.h"

namespace rgbdslam {
namespace {

/// Pixel (u, v) takes neighbour (nu, nv)'s feature when that is nearer than its own (distance d_n + 1).
inline void relax(DistanceMap& m, std::size_t i, std::size_t n) {
  const std::int32_t candidate = m.distance[n] + 1;
  if (candidate < m.distance[i]) {
    m.distance[i] = candidate;
    m.nearest[i] = m.nearest[n];
  }
}

/// Forward scan of rows [v0, v1), each over the columns u in [skew0 - v, skew1 - v) clipped to the image:
/// mask left, upper-left, up, upper-right (all earlier in raster order).
void forwardTile(DistanceMap& m, int v0, int v1, int skew0, int skew1) {
  const int W = m.width;
  for (int v = v0; v < v1; ++v) {
    const int u0 = std::max(0, skew0 - v), u1 = std::min(W, skew1 - v);
    for (int u = u0; u < u1; ++u) {
      const std::size_t i = std::size_t(v) * W + u;
      if (m.distance[i] == 0) continue;
      if (u > 0) relax(m, i, i - 1);
      if (v > 0) {
        const std::size_t up = i - W;
        if (u > 0) relax(m, i, up - 1);
        relax(m, i, up);
        if (u + 1 < W) relax(m, i, up + 1);
      }
    }
  }
}

/// Backward scan, the mirror image: rows v1-1 down to v0, columns right to left; mask right, lower-right, down,
/// lower-left.
void backwardTile(DistanceMap& m, int v0, int v1, int skew0, int skew1) {
  const int W = m.width, H = m.height;
  for (int v = v1 - 1; v >= v0; --v) {
    const int u0 = std::max(0, skew0 - v), u1 = std::min(W, skew1 - v);
    for (int u = u1 - 1; u >= u0; --u) {
      const std::size_t i = std::size_t(v) * W + u;
      if (m.distance[i] == 0) continue;
      if (u + 1 < W) relax(m, i, i + 1);
      if (v + 1 < H) {
        const std::size_t down = i + W;
        if (u + 1 < W) relax(m, i, down + 1);
        relax(m, i, down);
        if (u > 0) relax(m, i, down - 1);
      }
    }
  }
}

DistanceMap initialise(const Image<std::uint8_t>& features) {
  DistanceMap m;
  m.width = features.width(), m.height = features.height();
  m.distance.assign(features.size(), DistanceMap::kFar);
  m.nearest.assign(features.size(), DistanceMap::kNone);
  for (std::size_t i = 0; i < features.size(); ++i)
    if (features[i]) m.distance[i] = 0, m.nearest[i] = std::int32_t(i);
  return m;
}

}  // namespace

DistanceMap computeDistanceMap(const Image<std::uint8_t>& features, const DistanceMapOptions& options) {
  if (options.tile_rows < 1 || options.tile_columns < 1)
    fail("distance map: tile sizes must be positive ({} x {})", options.tile_rows, options.tile_columns);
  DistanceMap m = initialise(features);
  const int W = m.width, H = m.height;
  if (W == 0 || H == 0) return m;
  if (options.parallel) {
    // The same two scans, each row in two steps: the vertical neighbours (independent in u, vectorised) and
    // the horizontal chain. Equal to the raster scan's relaxations in another order, so the same distances.
    std::int32_t* d = m.distance.data();
    std::int32_t* f = m.nearest.data();
    grid_kernels::relaxAlongRowForward(d, f, W);
    for (int v = 1; v < H; ++v) {
      const std::size_t row = std::size_t(v) * W;
      grid_kernels::relaxFromRow(d + row, f + row, d + row - W, f + row - W, W);
      grid_kernels::relaxAlongRowForward(d + row, f + row, W);
    }
    grid_kernels::relaxAlongRowBackward(d + std::size_t(H - 1) * W, f + std::size_t(H - 1) * W, W);
    for (int v = H - 2; v >= 0; --v) {
      const std::size_t row = std::size_t(v) * W;
      grid_kernels::relaxFromRow(d + row, f + row, d + row + W, f + row + W, W);
      grid_kernels::relaxAlongRowBackward(d + row, f + row, W);
    }
    return m;
  }
  forwardTile(m, 0, H, 0, W + H);
  backwardTile(m, 0, H, 0, W + H);
  return m;
}

DistanceMap grid_kernels::computeDistanceMapTiled(const Image<std::uint8_t>& features, const DistanceMapOptions& options) {
  if (options.tile_rows < 1 || options.tile_columns < 1)
    fail("distance map: tile sizes must be positive ({} x {})", options.tile_rows, options.tile_columns);
  DistanceMap m = initialise(features);
  const int W = m.width, H = m.height;
  if (W == 0 || H == 0) return m;
  if (!options.parallel) {
    forwardTile(m, 0, H, 0, W + H);
    backwardTile(m, 0, H, 0, W + H);
    return m;
  }
  // Tiles over skewed coordinates s = u + v in [0, W + H - 1) and rows v: tile (r, c) covers rows
  // [r * th, (r + 1) * th) and s in [c * tw, (c + 1) * tw). Forward: (r, c) after (r, c - 1), (r - 1, c) and
  // (r - 1, c - 1), so the tiles of one anti-diagonal r + c = d are independent (Fig. 2).
  const int th = options.tile_rows, tw = options.tile_columns;
  const int rows = (H + th - 1) / th, cols = (W + H - 1 + tw - 1) / tw;
  auto wave = [&](int d, bool forward) {
    const int r_lo = std::max(0, d - (cols - 1)), r_hi = std::min(rows - 1, d);
    tbb::parallel_for(r_lo, r_hi + 1, [&](int r) {
      const int c = d - r;
      const int v0 = r * th, v1 = std::min(H, v0 + th);
      if (forward)
        forwardTile(m, v0, v1, c * tw, (c + 1) * tw);
      else
        backwardTile(m, v0, v1, c * tw, (c + 1) * tw);
    });
  };
  for (int d = 0; d <= rows + cols - 2; ++d) wave(d, true);
  // Backward: the same tiles in reverse order ((r, c) after (r, c + 1), (r + 1, c), (r + 1, c + 1)).
  for (int d = rows + cols - 2; d >= 0; --d) wave(d, false);
  return m;
}

DistanceMap computeDistanceMapBruteForce(const Image<std::uint8_t>& features) {
  DistanceMap m = initialise(features);
  std::vector<int> fu, fv;
  for (int v = 0; v < features.height(); ++v)
    for (int u = 0; u < features.width(); ++u)
      if (features(u, v)) fu.push_back(u), fv.push_back(v);
  for (int v = 0; v < m.height; ++v)
    for (int u = 0; u < m.width; ++u) {
      const std::size_t i = std::size_t(v) * m.width + u;
      for (std::size_t k = 0; k < fu.size(); ++k) {
        const std::int32_t d = std::max(std::abs(fu[k] - u), std::abs(fv[k] - v));
        if (d < m.distance[i]) m.distance[i] = d, m.nearest[i] = fv[k] * m.width + fu[k];
      }
    }
  return m;
}

}  // namespace rgbdslam
