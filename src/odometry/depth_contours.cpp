#include "rgbdslam/odometry/depth_contours.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"
#include "odometry/contour_kernels.h"

namespace rgbdslam {

std::size_t DepthContours::sampleCount() const {
  std::size_t n = 0;
  for (const auto& c : contours) n += c.samples.size();
  return n;
}

double DepthContours::totalArcLength() const {
  double s = 0.0;
  for (const auto& c : contours) s += c.arc_length;
  return s;
}

namespace {

constexpr int kDu[8] = {1, 1, 0, -1, -1, -1, 0, 1};
constexpr int kDv[8] = {0, 1, 1, 1, 0, -1, -1, -1};

}  // namespace

Image<float> depthGradientNorm(const DepthImage& depth) {
  Image<float> out(depth.width(), depth.height(), 0.0f);
  const contour_kernels::GradientImage g{depth.data(), depth.width(), depth.height(), 0.0f};
  parallelFor(0, depth.height(), [&](int v) {
    for (int u = 0; u < depth.width(); ++u) {
      float gx, gy, mean;
      if (contour_kernels::sobelAt(g, u, v, gx, gy, mean)) out(u, v) = std::sqrt(gx * gx + gy * gy);
    }
  });
  return out;
}

DepthContours extractDepthContours(const DepthImage& depth, const PinholeCamera& camera, const ContourOptions& options) {
  if (depth.width() != camera.width || depth.height() != camera.height)
    fail("extractDepthContours: depth is {}x{} but the camera is {}x{}", depth.width(), depth.height(), camera.width,
         camera.height);
  if (options.sample_spacing < 1) fail("contours: sample_spacing must be >= 1 (got {})", options.sample_spacing);
  const int W = depth.width(), H = depth.height();
  // 1. Thresholded gradient norm, near side of the step only (Sect. 3.2), vectorised (contour_kernels.h).
  Image<std::uint8_t> candidate(W, H, 0);
  Image<Eigen::Vector2f> tangent(W, H, Eigen::Vector2f::Zero());
  static_assert(sizeof(Eigen::Vector2f) == 2 * sizeof(float));
  const contour_kernels::GradientImage g{depth.data(), W, H, options.relative_gradient_threshold};
  parallelFor(0, H, [&](int v) {
    contour_kernels::edgeRow(g, v, candidate.row(v), reinterpret_cast<float*>(tangent.row(v)));
  });

  // 2. Edge linking: follow unvisited 8-neighbours, preferring the one that best continues the current direction
  // (the edge tangent at the start), never across a depth jump (foreground and background edges stay apart).
  Image<std::uint8_t> visited(W, H, 0);
  auto trace = [&](int u, int v, Eigen::Vector2f direction, std::vector<std::pair<int, int>>& chain) {
    for (;;) {
      const float d = depth(u, v);
      int best = -1;
      float best_score = -2.0f;
      for (int k = 0; k < 8; ++k) {
        const int nu = u + kDu[k], nv = v + kDv[k];
        if (!candidate.inside(nu, nv) || !candidate(nu, nv) || visited(nu, nv)) continue;
        if (std::abs(depth(nu, nv) - d) > options.max_link_jump * d) continue;
        const float score = Eigen::Vector2f(float(kDu[k]), float(kDv[k])).normalized().dot(direction);
        if (score > best_score) best_score = score, best = k;
      }
      if (best < 0) return;
      const Eigen::Vector2f step = Eigen::Vector2f(float(kDu[best]), float(kDv[best])).normalized();
      direction = (0.5f * direction + 0.5f * step).normalized();  // smoothed running direction
      u += kDu[best], v += kDv[best];
      visited(u, v) = 1;
      chain.emplace_back(u, v);
    }
  };
  std::vector<std::vector<std::pair<int, int>>> chains;
  std::size_t kept_pixels = 0;
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      if (!candidate(u, v) || visited(u, v)) continue;
      visited(u, v) = 1;
      std::vector<std::pair<int, int>> forward{{u, v}}, backward;
      trace(u, v, tangent(u, v), forward);
      trace(u, v, -tangent(u, v), backward);
      if (int(forward.size() + backward.size()) < options.min_length_pixels) continue;
      std::reverse(backward.begin(), backward.end());
      backward.insert(backward.end(), forward.begin(), forward.end());
      kept_pixels += backward.size();
      chains.push_back(std::move(backward));
    }
  std::sort(chains.begin(), chains.end(), [](const auto& a, const auto& b) { return a.size() > b.size(); });

  // 3. Back-projection, arc length, and samples that each carry the arc length around them (Eq. 2's integral).
  int spacing = options.sample_spacing;
  if (options.max_samples > 0 && kept_pixels > std::size_t(options.max_samples))
    spacing = std::max<int>(spacing, int((kept_pixels + options.max_samples - 1) / options.max_samples));
  DepthContours out;
  out.width = W, out.height = H;
  out.edges = Image<std::uint8_t>(W, H, 0);
  for (const auto& chain : chains) {
    const int n = int(chain.size());
    std::vector<Eigen::Vector3f> points(n);
    std::vector<float> s(n, 0.0f);  // cumulative arc length
    for (int i = 0; i < n; ++i) {
      const auto [u, v] = chain[i];
      out.edges(u, v) = 1;
      points[i] = camera.backproject(u, v, depth(u, v)).cast<float>();
      if (i > 0) s[i] = s[i - 1] + (points[i] - points[i - 1]).norm();
    }
    Contour c;
    c.pixels = n;
    c.arc_length = s.back();
    if (!(c.arc_length > 0.0f)) continue;
    std::vector<int> picked;
    for (int i = 0; i < n; i += spacing) picked.push_back(i);
    if (picked.back() != n - 1) picked.push_back(n - 1);
    for (std::size_t j = 0; j < picked.size(); ++j) {
      const int i = picked[j];
      const float lo = j == 0 ? s[i] : 0.5f * (s[i] + s[picked[j - 1]]);
      const float hi = j + 1 == picked.size() ? s[i] : 0.5f * (s[i] + s[picked[j + 1]]);
      c.samples.push_back({chain[i].first, chain[i].second, points[i], hi - lo});
    }
    out.contours.push_back(std::move(c));
  }
  return out;
}

}  // namespace rgbdslam
