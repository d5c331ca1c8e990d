// Landmark extraction, seed 000 Sect. 3.1: border clipping, optional foreground cut, subsampling.
#include "rgbdslam/preprocess/landmarks.h"

#include <algorithm>
#include <cmath>

#include "rgbdslam/core/error.h"
#include "rgbdslam/preprocess/colour.h"

namespace rgbdslam {
namespace {

/// SplitMix64 (Steele et al. 2014): the same landmarks for a seed on every standard library, which
/// std::uniform_int_distribution does not promise.
class SplitMix64 {
 public:
  explicit SplitMix64(std::uint64_t seed) : state_(seed) {}
  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  /// In [0, bound); the modulo bias is below bound / 2^64, far beneath anything measurable here.
  std::uint64_t below(std::uint64_t bound) { return next() % bound; }

 private:
  std::uint64_t state_;
};

struct Band {
  int u0, u1, v0, v1;  // candidate pixels: u0 <= u < u1, v0 <= v < v1
};

/// `keep` of the items, spread evenly over them (distinct whenever keep <= items.size()).
std::vector<std::size_t> evenlySpaced(const std::vector<std::size_t>& items, std::size_t keep) {
  std::vector<std::size_t> kept(keep);
  for (std::size_t k = 0; k < keep; ++k) kept[k] = items[std::size_t((double(k) + 0.5) * items.size() / keep)];
  return kept;
}

/// Nodes of a square grid of step s (pixels, s >= 1) over the band that are candidates, in raster order.
template <class IsCandidate>
std::vector<std::size_t> gridNodes(const Band& band, int width, double step, IsCandidate&& candidate) {
  std::vector<std::size_t> nodes;
  for (int j = 0;; ++j) {
    const int v = band.v0 + int((j + 0.5) * step);
    if (v >= band.v1) break;
    for (int i = 0;; ++i) {
      const int u = band.u0 + int((i + 0.5) * step);
      if (u >= band.u1) break;
      if (candidate(u, v)) nodes.push_back(std::size_t(v) * width + u);
    }
  }
  return nodes;
}

/// Normal-space bin of a unit normal (Rusinkiewicz & Levoy 2001, Sect. 3.2): 6 rings of 15 deg from the viewing
/// axis, the first one whole and the others cut into 12 sectors of 30 deg (67 bins), plus bin kNoNormalBin.
constexpr int kRings = 6, kSectors = 12, kNormalBins = 1 + (kRings - 1) * kSectors, kNoNormalBin = kNormalBins;
int normalBin(const Eigen::Vector3f& n) {
  if (!(n.squaredNorm() > 0.5f)) return kNoNormalBin;
  const float tilt = std::acos(std::min(1.0f, std::abs(n.z())));  // 0 = facing the camera head on
  const int ring = std::min(kRings - 1, int(tilt / float(M_PI / 2.0) * kRings));
  if (ring == 0) return 0;
  const float azimuth = std::atan2(n.y(), n.x()) + float(M_PI);  // [0, 2 pi]
  const int sector = std::min(kSectors - 1, int(azimuth / float(2.0 * M_PI) * kSectors));
  return 1 + (ring - 1) * kSectors + sector;
}

}  // namespace

void validate(const LandmarkOptions& o) {
  if (o.count < 0) fail("landmarks: count {} must be >= 0 (0 keeps every point)", o.count);
  if (o.reference_count < 0)
    fail("landmarks: reference_count {} must be >= 0 (0 = the same as count)", o.reference_count);
  if (!(o.border_fraction >= 0.0 && o.border_fraction < 0.5))
    fail("landmarks: border_fraction {} must lie in [0, 0.5)", o.border_fraction);
  if (o.sampling != "random" && o.sampling != "uniform" && o.sampling != "normal-space")
    fail("landmarks: unknown sampling '{}' (expected random, uniform or normal-space)", o.sampling);
  if (!(o.foreground_depth >= 0.0f) || !std::isfinite(o.foreground_depth))
    fail("landmarks: foreground_depth {} must be a finite depth >= 0 (0 = no foreground cut)", o.foreground_depth);
}

Landmarks extractLandmarks(const DepthImage& depth, const ColourImage& colour, const PinholeCamera& camera,
                           const LandmarkOptions& options, const NormalMap* normals) {
  validate(options);
  if (options.sampling == "normal-space" &&
      (normals == nullptr || normals->width() != depth.width() || normals->height() != depth.height()))
    fail("landmarks: normal-space sampling needs the depth image's normal map ({}x{})", depth.width(),
         depth.height());
  const int w = depth.width(), h = depth.height();
  if (camera.width != w || camera.height != h)
    fail("landmarks: depth image is {}x{} but the camera is {}x{}", w, h, camera.width, camera.height);
  if (!camera.valid()) fail("landmarks: camera has no valid intrinsics (fx {}, fy {})", camera.fx, camera.fy);
  if (!colour.empty() && (colour.width() != w || colour.height() != h))
    fail("landmarks: colour image is {}x{} but the depth image is {}x{} (landmarks need registered colour)",
         colour.width(), colour.height(), w, h);

  // Clip the band at the edge of the sensor domain (Sect. 3.1), floor(fraction x size) pixels per side.
  const int bu = int(options.border_fraction * w), bv = int(options.border_fraction * h);
  const Band band{bu, w - bu, bv, h - bv};
  const float near_limit = options.foreground_depth;
  auto is_candidate = [&](int u, int v) {
    const float d = depth(u, v);
    return validDepth(d) && (near_limit <= 0.0f || d < near_limit);
  };
  auto for_each_candidate = [&](auto&& visit) {
    for (int v = band.v0; v < band.v1; ++v)
      for (int u = band.u0; u < band.u1; ++u)
        if (is_candidate(u, v)) visit(std::size_t(v) * w + u);
  };
  std::size_t n = 0;
  for_each_candidate([&](std::size_t) { ++n; });

  const std::size_t keep = options.count == 0 ? n : std::min<std::size_t>(options.count, n);
  std::vector<std::size_t> chosen;
  chosen.reserve(keep);
  if (keep == n) {
    for_each_candidate([&](std::size_t i) { chosen.push_back(i); });
  } else if (options.sampling == "random") {
    // Selection sampling (Knuth, TAOCP Vol. 2, Algorithm 3.4.2 S): take each candidate with probability
    // (still needed) / (still unseen), which yields a uniformly random subset of exactly `keep`, already in
    // raster order, without storing the candidates.
    SplitMix64 rng(options.seed);
    std::size_t seen = 0;
    for_each_candidate([&](std::size_t i) {
      if (rng.below(n - seen++) < keep - chosen.size()) chosen.push_back(i);
    });
  } else if (options.sampling == "normal-space") {
    // Normal-space sampling: the bins take turns, each giving a random one of its remaining candidates (a
    // partial Fisher-Yates draw), so every orientation present gets the same share until it runs out.
    std::vector<std::vector<std::size_t>> bins(kNormalBins + 1);
    for_each_candidate([&](std::size_t i) { bins[normalBin(normals->data()[i])].push_back(i); });
    SplitMix64 rng(options.seed);
    std::vector<std::size_t> drawn(bins.size(), 0);
    while (chosen.size() < keep) {
      for (std::size_t b = 0; b < bins.size() && chosen.size() < keep; ++b) {
        std::vector<std::size_t>& bin = bins[b];
        if (drawn[b] == bin.size()) continue;
        std::swap(bin[drawn[b]], bin[drawn[b] + rng.below(bin.size() - drawn[b])]);
        chosen.push_back(bin[drawn[b]++]);
      }
    }
    std::sort(chosen.begin(), chosen.end());  // raster order, as the other samplings give
  } else {
    // Uniform: the coarsest square grid with at least `keep` candidate nodes (step shrunk from the
    // estimate sqrt(n / keep); at step 1 every candidate is a node), then `keep` of them evenly.
    double step = std::sqrt(double(n) / double(keep));
    std::vector<std::size_t> nodes = gridNodes(band, w, step, is_candidate);
    while (nodes.size() < keep) {
      step = std::max(1.0, step * 0.97);
      nodes = gridNodes(band, w, step, is_candidate);
    }
    chosen = evenlySpaced(nodes, keep);
  }

  Landmarks out;
  for (auto* column : {&out.x, &out.y, &out.z, &out.r, &out.g, &out.b}) column->resize(keep);
  out.u.resize(keep);
  out.v.resize(keep);
  for (std::size_t k = 0; k < keep; ++k) {
    const int u = int(chosen[k] % w), v = int(chosen[k] / w);
    const Eigen::Vector3d p = camera.backproject(u, v, depth(u, v));
    const Eigen::Vector3f c = colour.empty() ? Eigen::Vector3f::Constant(1.0f / 3.0f) : normalisedRgb(colour(u, v));
    out.x[k] = float(p.x()), out.y[k] = float(p.y()), out.z[k] = float(p.z());
    out.r[k] = c.x(), out.g[k] = c.y(), out.b[k] = c.z();
    out.u[k] = u, out.v[k] = v;
  }
  return out;
}

std::vector<float> packPhotogeometric(const Landmarks& landmarks, float alpha, float length_unit) {
  if (!(alpha >= 0.0f && alpha <= 1.0f)) fail("photogeometric weight alpha {} must lie in [0, 1] (Eq. 4)", alpha);
  if (!(length_unit > 0.0f) || !std::isfinite(length_unit))
    fail("photogeometric length unit {} must be a positive number of metres", length_unit);
  const float wg = std::sqrt(1.0f - alpha) / length_unit, wp = std::sqrt(alpha);
  std::vector<float> rows(landmarks.size() * 6);
  for (std::size_t k = 0; k < landmarks.size(); ++k) {
    float* row = &rows[6 * k];
    row[0] = wg * landmarks.x[k], row[1] = wg * landmarks.y[k], row[2] = wg * landmarks.z[k];
    row[3] = wp * landmarks.r[k], row[4] = wp * landmarks.g[k], row[5] = wp * landmarks.b[k];
  }
  return rows;
}

}  // namespace rgbdslam
