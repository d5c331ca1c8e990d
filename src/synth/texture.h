#pragma once
// Mip-mapped RGB albedo textures, addressed in metres on a surface, and the procedural generators that
// paint them (value noise, planks, wallpaper stripes, posters of random shapes ...). All generators are
// deterministic functions of their seed.
#include <Eigen/Core>
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <vector>

namespace rgbdslam::synth::detail {

class Texture {
 public:
  Texture() = default;
  /// level0: width * height RGB triplets in [0, 1], row-major. Mip levels are 2x2 box averages.
  Texture(int width, int height, std::vector<float> level0, double texel_m, bool repeat);

  int width() const { return levels_.empty() ? 0 : levels_[0].width; }
  int height() const { return levels_.empty() ? 0 : levels_[0].height; }
  double texelSize() const { return texel_m_; }
  double widthMetres() const { return width() * texel_m_; }
  double heightMetres() const { return height() * texel_m_; }

  /// Trilinear lookup at surface coordinates (s, t) in metres; footprint_m is the size of the pixel's
  /// footprint on the surface, which selects the mip level (so distant detail is averaged, not aliased).
  Eigen::Vector3f sample(double s, double t, double footprint_m) const;

 private:
  struct Level {
    int width = 0, height = 0;
    double inv_texel = 1.0;  ///< texels per metre at this level
    std::vector<float> rgb;
  };
  Eigen::Vector3f bilinear(const Level& level, double x, double y) const;

  std::vector<Level> levels_;
  double texel_m_ = 0.004;
  bool repeat_ = true;
};

/// Fractal value noise in [0, 1], periodic with `period` (a power of two) lattice cells at the first octave;
/// each later octave doubles frequency and period, so the sum tiles too. The lattices are tabulated once.
class FractalNoise {
 public:
  FractalNoise(int period, int octaves, std::uint64_t seed, double gain = 0.5);
  /// x, y in lattice units of the first octave.
  float operator()(double x, double y) const;

 private:
  struct Octave {
    int period = 1;
    double frequency = 1;
    float amplitude = 1;
    std::vector<float> lattice;
  };
  std::vector<Octave> octaves_;
};

// Procedural textures. Sizes are in texels; texel_m fixes their physical size.
Texture plasterTexture(std::uint64_t seed, const Eigen::Vector3f& colour, float contrast, double texel_m = 0.005);
Texture plankTexture(std::uint64_t seed, double texel_m = 0.004);
Texture wallpaperTexture(std::uint64_t seed, double texel_m = 0.004);
Texture woodTexture(std::uint64_t seed, const Eigen::Vector3f& colour, double texel_m = 0.002);
Texture cardboardTexture(std::uint64_t seed, double texel_m = 0.002);
Texture booksTexture(std::uint64_t seed, double texel_m = 0.002);
Texture rugTexture(std::uint64_t seed, double texel_m = 0.004);
Texture paintedTexture(std::uint64_t seed, const Eigen::Vector3f& colour, double texel_m = 0.002);
/// A "poster": a gradient background under many random coloured shapes, blocks of fine text-like marks and
/// high-frequency noise; width x height texels, not repeating.
Texture posterTexture(std::uint64_t seed, int width, int height, double texel_m);

// Inline: the renderer calls these for every pixel.

/// log2 to about 0.01: the float's exponent plus a quadratic fit of log2 on the mantissa in [1, 2).
inline float approxLog2(float x) {
  const auto bits = std::bit_cast<std::uint32_t>(x);
  const float exponent = static_cast<float>(static_cast<int>((bits >> 23) & 0xFF) - 127);
  const float m = std::bit_cast<float>((bits & 0x007FFFFFu) | 0x3F800000u);
  return exponent + (-0.34484843f * m + 2.02466578f) * m - 1.67487759f;
}

inline Eigen::Vector3f Texture::bilinear(const Level& level, double x, double y) const {
  const double fx = std::floor(x), fy = std::floor(y);
  const long long ix = static_cast<long long>(fx), iy = static_cast<long long>(fy);
  long long x0, x1, y0, y1;
  if (repeat_) {  // power-of-two sizes: wrap with a mask
    const long long wx = level.width - 1, wy = level.height - 1;
    x0 = ix & wx, x1 = (ix + 1) & wx, y0 = iy & wy, y1 = (iy + 1) & wy;
  } else {
    x0 = std::clamp<long long>(ix, 0, level.width - 1), x1 = std::clamp<long long>(ix + 1, 0, level.width - 1);
    y0 = std::clamp<long long>(iy, 0, level.height - 1), y1 = std::clamp<long long>(iy + 1, 0, level.height - 1);
  }
  const float tx = static_cast<float>(x - fx), ty = static_cast<float>(y - fy);
  const float* r0 = level.rgb.data() + y0 * level.width * 3;
  const float* r1 = level.rgb.data() + y1 * level.width * 3;
  const float w00 = (1 - tx) * (1 - ty), w10 = tx * (1 - ty), w01 = (1 - tx) * ty, w11 = tx * ty;
  Eigen::Vector3f c;
  for (int k = 0; k < 3; ++k)
    c[k] = w00 * r0[x0 * 3 + k] + w10 * r0[x1 * 3 + k] + w01 * r1[x0 * 3 + k] + w11 * r1[x1 * 3 + k];
  return c;
}

inline Eigen::Vector3f Texture::sample(double s, double t, double footprint_m) const {
  const double ratio = footprint_m / texel_m_;
  const float lod = ratio <= 1.0 ? 0.0f
                                 : std::min(approxLog2(static_cast<float>(ratio)), static_cast<float>(levels_.size() - 1));
  const int l0 = static_cast<int>(lod);
  const int l1 = std::min(l0 + 1, static_cast<int>(levels_.size()) - 1);
  const float w = lod - static_cast<float>(l0);
  const Level& fine = levels_[l0];
  const Eigen::Vector3f c0 = bilinear(fine, s * fine.inv_texel - 0.5, t * fine.inv_texel - 0.5);
  if (w <= 0.0f || l1 == l0) return c0;
  const Level& coarse = levels_[l1];
  return c0 * (1 - w) + bilinear(coarse, s * coarse.inv_texel - 0.5, t * coarse.inv_texel - 0.5) * w;
}

}  // namespace rgbdslam::synth::detail
