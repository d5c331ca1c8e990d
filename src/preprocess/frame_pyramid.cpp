#include "rgbdslam/preprocess/frame_pyramid.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "rgbdslam/core/error.h"
#include "preprocess/preprocess_kernels.h"
#include "rgbdslam/core/parallel.h"

namespace rgbdslam {
namespace {

/// The range-weight table of the bilateral filter over |d - d0| in [0, 4 sigma] (beyond: weight 0): exp()
/// per tap is the filter's whole cost otherwise.
constexpr int kRangeBins = 256;
std::vector<float> rangeWeights(const BilateralOptions& options) {
  const float range_limit = 4.0f * options.sigma_depth;
  const float bins_per_metre = (kRangeBins - 1) / range_limit;
  std::vector<float> range_weight(kRangeBins);
  for (int i = 0; i < kRangeBins; ++i) {
    const float diff = i / bins_per_metre;
    range_weight[i] = std::exp(-diff * diff / (2.0f * options.sigma_depth * options.sigma_depth));
  }
  return range_weight;
}

/// The radius-1 filter with clipping to [min_depth, max_depth] folded in (one pass over the raw image),
/// row by row through the dispatched kernel (preprocess_simd.cpp).
void bilateral3ClippedInto(const DepthImage& raw, const BilateralOptions& options, float min_depth, float max_depth,
                           DepthImage& out) {
  const std::vector<float> range_weight = rangeWeights(options);
  preprocess_kernels::Bilateral3 k{};
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx)
      k.spatial[(dy + 1) * 3 + dx + 1] =
          std::exp(-(dx * dx + dy * dy) / (2.0f * options.sigma_space * options.sigma_space));
  k.range_weight = range_weight.data();
  k.range_bins = kRangeBins;
  k.range_limit = 4.0f * options.sigma_depth;
  k.bins_per_metre = (kRangeBins - 1) / k.range_limit;
  k.min_depth = min_depth, k.max_depth = max_depth;
  const int w = raw.width(), h = raw.height();
  out.ensureSize(w, h);
  // Bands of rows: within one, the pairs with the row above come from the previous row (bilateral3Rows).
  constexpr int kBand = 16;
  parallelFor(0, (h + kBand - 1) / kBand, [&](int band) {
    preprocess_kernels::bilateral3Rows(raw.data(), w, h, band * kBand, std::min(h, (band + 1) * kBand), k, out.data());
  });
}

DepthImage bilateral3Clipped(const DepthImage& raw, const BilateralOptions& options, float min_depth, float max_depth) {
  DepthImage out;
  bilateral3ClippedInto(raw, options, min_depth, max_depth, out);
  return out;
}

}  // namespace

DepthImage bilateralFilterDepth(const DepthImage& depth, const BilateralOptions& options) {
  if (options.radius <= 0) return depth;
  if (options.radius == 1)  // every valid (> 0) depth kept: the smallest positive float up to +inf
    return bilateral3Clipped(depth, options, std::numeric_limits<float>::denorm_min(),
                             std::numeric_limits<float>::infinity());
  return bilateralFilterDepthReference(depth, options);
}

DepthImage bilateralFilterDepthReference(const DepthImage& depth, const BilateralOptions& options) {
  if (options.radius <= 0) return depth;
  const int w = depth.width(), h = depth.height(), r = options.radius;
  // Spatial weights are the same for every pixel: tabulate them once.
  std::vector<float> spatial((2 * r + 1) * (2 * r + 1));
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx)
      spatial[(dy + r) * (2 * r + 1) + dx + r] =
          std::exp(-(dx * dx + dy * dy) / (2.0f * options.sigma_space * options.sigma_space));
  const float range_limit = 4.0f * options.sigma_depth;
  const float bins_per_metre = (kRangeBins - 1) / range_limit;
  const std::vector<float> range_weight = rangeWeights(options);
  DepthImage out(w, h, 0.0f);
  parallelFor(0, h, [&](int v) {
    for (int u = 0; u < w; ++u) {
      const float d0 = depth(u, v);
      if (!validDepth(d0)) continue;
      float sum = 0.0f, weight = 0.0f;
      for (int dy = std::max(-r, -v); dy <= std::min(r, h - 1 - v); ++dy) {
        const float* row = depth.row(v + dy);
        const float* sw = &spatial[(dy + r) * (2 * r + 1) + r];
        for (int dx = std::max(-r, -u); dx <= std::min(r, w - 1 - u); ++dx) {
          const float d = row[u + dx];
          if (!validDepth(d)) continue;
          const float diff = std::abs(d - d0);
          if (diff >= range_limit) continue;
          const float wgt = sw[dx] * range_weight[int(diff * bins_per_metre + 0.5f)];
          sum += wgt * d;
          weight += wgt;
        }
      }
      out(u, v) = sum / weight;  // weight >= 1 from the centre pixel itself
    }
  });
  return out;
}

DepthImage downsampleDepth(const DepthImage& depth, float max_relative_jump) {
  DepthImage out;
  downsampleDepthInto(depth, max_relative_jump, out);
  return out;
}

void downsampleDepthInto(const DepthImage& depth, float max_relative_jump, DepthImage& out) {
  if (&depth == &out) fail("downsampleDepthInto: the output must not be the input");
  const int w = depth.width() / 2, h = depth.height() / 2;
  out.ensureSize(w, h);
  // Each 2x2 block's valid depths near its first valid one, averaged (preprocess_kernels::downsampleRow).
  parallelFor(0, h, [&](int v) {
    preprocess_kernels::downsampleRow(depth.row(2 * v), depth.row(2 * v + 1), w, max_relative_jump, out.row(v));
  });
}

namespace {
/// Pixel (u, v) of a depth image in the camera frame (zero without a valid depth): the one formula of the full and
/// the strided vertex maps (preprocess_kernels::BackProjection), so both give the same bits.
preprocess_kernels::BackProjection backProjection(const PinholeCamera& camera) {
  return {1.0f / float(camera.fx), 1.0f / float(camera.fy), float(camera.cx), float(camera.cy)};
}
}  // namespace

VertexMap computeVertexMap(const DepthImage& depth, const PinholeCamera& camera) {
  VertexMap vertices;
  computeVertexMapInto(depth, camera, vertices);
  return vertices;
}

void computeVertexMapInto(const DepthImage& depth, const PinholeCamera& camera, VertexMap& vertices) {
  vertices.ensureSize(depth.width(), depth.height(), Eigen::Vector3f::Zero());
  const preprocess_kernels::BackProjection project = backProjection(camera);
  parallelFor(0, depth.height(), [&](int v) {
    for (int u = 0; u < depth.width(); ++u) project.at(depth.data(), depth.width(), u, v, vertices(u, v).data());
  });
}

NormalMap computeNormalMap(const VertexMap& vertices, float max_relative_jump) {
  NormalMap normals;
  computeNormalMapInto(vertices, max_relative_jump, normals);
  return normals;
}

void computeNormalMapInto(const VertexMap& vertices, float max_relative_jump, NormalMap& normals) {
  if (&vertices == &normals) fail("computeNormalMapInto: the output must not be the input");
  const int w = vertices.width(), h = vertices.height();
  // The rows' kernels write columns 1..w-2 of rows 1..h-2: a reused map's border is cleared here.
  if (!normals.ensureSize(w, h, Eigen::Vector3f::Zero())) {
    for (int u = 0; u < w; ++u) normals(u, 0).setZero(), normals(u, h - 1).setZero();
    for (int v = 0; v < h; ++v) normals(0, v).setZero(), normals(w - 1, v).setZero();
  }
  static_assert(sizeof(Eigen::Vector3f) == 3 * sizeof(float), "vertex and normal maps are packed xyz");
  const float* in = vertices.data() ? vertices.data()->data() : nullptr;
  float* out = normals.data() ? normals.data()->data() : nullptr;
  parallelFor(1, h - 1, [&](int v) {
    preprocess_kernels::normalRow(in, w, v, max_relative_jump, out + std::size_t(v) * w * 3);
  });
}

NormalMap computeNormalMapReference(const VertexMap& vertices, float max_relative_jump) {
  const int w = vertices.width(), h = vertices.height();
  NormalMap normals(w, h, Eigen::Vector3f::Zero());
  for (int v = 1; v < h - 1; ++v)
    for (int u = 1; u < w - 1; ++u) {
      const Eigen::Vector3f& c = vertices(u, v);
      if (!validVertex(c)) continue;
      const Eigen::Vector3f &l = vertices(u - 1, v), &r = vertices(u + 1, v);
      const Eigen::Vector3f &t = vertices(u, v - 1), &b = vertices(u, v + 1);
      if (!validVertex(l) || !validVertex(r) || !validVertex(t) || !validVertex(b)) continue;
      const float max_depth_jump = max_relative_jump * c.z();
      if (std::abs(l.z() - c.z()) > max_depth_jump || std::abs(r.z() - c.z()) > max_depth_jump ||
          std::abs(t.z() - c.z()) > max_depth_jump || std::abs(b.z() - c.z()) > max_depth_jump)
        continue;
      Eigen::Vector3f n = (r - l).cross(b - t);
      const float norm = n.norm();
      if (!(norm > 0.0f)) continue;
      n /= norm;
      if (n.dot(c) > 0.0f) n = -n;  // face the camera
      normals(u, v) = n;
    }
  return normals;
}

namespace {

/// computeVertexMap + computeNormalMap on every `stride`-th row and column only (the pixels a strided ICP pairs;
/// zero elsewhere), with the same values there: the neighbours a normal needs are back-projected on the fly.
/// Maps of this size that already hold this stride's grid are overwritten there only.
void stridedVertexNormalMaps(const DepthImage& depth, const PinholeCamera& camera, int stride, float max_relative_jump,
                             PyramidLevel& level) {
  const int w = depth.width(), h = depth.height();
  VertexMap& vertices = level.vertices;
  NormalMap& normals = level.normals;
  if (level.map_stride != stride || vertices.width() != w || vertices.height() != h || normals.width() != w ||
      normals.height() != h) {
    vertices = VertexMap(w, h, Eigen::Vector3f::Zero());
    normals = NormalMap(w, h, Eigen::Vector3f::Zero());
    level.map_stride = stride;
  }
  const preprocess_kernels::BackProjection project = backProjection(camera);
  parallelFor(0, (h + stride - 1) / stride, [&](int row) {
    const int v = row * stride;
    preprocess_kernels::stridedVertexNormalRow(depth.data(), w, h, v, stride, project, max_relative_jump,
                                               vertices.row(v)->data(), normals.row(v)->data());
  });
}

}  // namespace

FramePyramid buildFramePyramid(const DepthImage& depth, const PinholeCamera& camera, const PyramidOptions& options,
                               std::span<const int> strides) {
  FramePyramid pyramid;
  buildFramePyramidInto(pyramid, depth, camera, options, strides);
  return pyramid;
}

void buildFramePyramidInto(FramePyramid& pyramid, const DepthImage& depth, const PinholeCamera& camera,
                           const PyramidOptions& options, std::span<const int> strides) {
  if (options.levels < 1) fail("pyramid needs at least one level (got {})", options.levels);
  if (depth.width() != camera.width || depth.height() != camera.height)
    fail("depth image is {}x{} but the camera is {}x{}", depth.width(), depth.height(), camera.width, camera.height);
  pyramid.levels.resize(options.levels);
  pyramid.levels[0].camera = camera.ideal();
  if (options.bilateral.radius == 1) {  // clipping folded into the filter's pass
    bilateral3ClippedInto(depth, options.bilateral, options.min_depth, options.max_depth, pyramid.levels[0].depth);
  } else {
    DepthImage clipped = depth;
    for (std::size_t i = 0; i < clipped.size(); ++i)
      if (clipped[i] < options.min_depth || clipped[i] > options.max_depth || !std::isfinite(clipped[i]))
        clipped[i] = 0;
    pyramid.levels[0].depth = bilateralFilterDepth(clipped, options.bilateral);
  }
  for (int l = 1; l < options.levels; ++l) {
    // Coarser pixels see larger depth steps on the same slanted surface: the threshold doubles per level.
    downsampleDepthInto(pyramid.levels[l - 1].depth, options.max_depth_jump * float(1 << (l - 1)), pyramid.levels[l].depth);
    pyramid.levels[l].camera = pyramid.levels[l - 1].camera.scaled(0.5);
    // scaled() rounds; the image size is what the data really has.
    pyramid.levels[l].camera.width = pyramid.levels[l].depth.width();
    pyramid.levels[l].camera.height = pyramid.levels[l].depth.height();
  }
  for (int l = 0; l < options.levels; ++l) {
    auto& level = pyramid.levels[l];
    const float jump = options.max_depth_jump * float(1 << l);
    if (const int stride = l < int(strides.size()) ? strides[l] : 1; stride > 1) {
      stridedVertexNormalMaps(level.depth, level.camera, stride, jump, level);
      continue;
    }
    computeVertexMapInto(level.depth, level.camera, level.vertices);  // a reused pyramid keeps its buffers
    computeNormalMapInto(level.vertices, jump, level.normals);
    level.map_stride = 1;
  }
}

void addIntensityPyramid(FramePyramid& pyramid, const GreyImage& grey) {
  if (pyramid.levels.empty()) return;
  const DepthImage& d0 = pyramid.levels[0].depth;
  if (grey.width() != d0.width() || grey.height() != d0.height())
    fail("intensity image is {}x{} but pyramid level 0 is {}x{}", grey.width(), grey.height(), d0.width(), d0.height());
  pyramid.levels[0].intensity = grey;
  addCoarseIntensityLevels(pyramid);
}

void addCoarseIntensityLevels(FramePyramid& pyramid) {
  if (pyramid.levels.empty()) return;
  const DepthImage& d0 = pyramid.levels[0].depth;
  const GreyImage& i0 = pyramid.levels[0].intensity;
  if (i0.width() != d0.width() || i0.height() != d0.height())
    fail("intensity image is {}x{} but pyramid level 0 is {}x{}", i0.width(), i0.height(), d0.width(), d0.height());
  for (std::size_t l = 1; l < pyramid.levels.size(); ++l) {
    const GreyImage& fine = pyramid.levels[l - 1].intensity;
    const int w = pyramid.levels[l].depth.width(), h = pyramid.levels[l].depth.height();
    GreyImage& coarse = pyramid.levels[l].intensity;
    coarse.ensureSize(w, h);
    parallelFor(0, h, [&](int v) {
      for (int u = 0; u < w; ++u) {
        const int x = std::min(2 * u, fine.width() - 1), y = std::min(2 * v, fine.height() - 1);
        const int x1 = std::min(x + 1, fine.width() - 1), y1 = std::min(y + 1, fine.height() - 1);
        coarse(u, v) = 0.25f * (fine(x, y) + fine(x1, y) + fine(x, y1) + fine(x1, y1));
      }
    });
  }
}

}  // namespace rgbdslam
