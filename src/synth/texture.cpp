#include "texture.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "random.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"

namespace rgbdslam::synth::detail {
namespace {

using Eigen::Vector3f;

int wrapIndex(int i, int n) {
  const int m = i % n;
  return m < 0 ? m + n : m;
}

/// Fills a width x height texture by calling texel(x, y) in parallel rows.
std::vector<float> paint(int width, int height, const std::function<Vector3f(int, int)>& texel) {
  std::vector<float> rgb(static_cast<std::size_t>(width) * height * 3);
  parallelFor(0, height, [&](int y) {
    float* row = rgb.data() + static_cast<std::size_t>(y) * width * 3;
    for (int x = 0; x < width; ++x) {
      const Vector3f c = texel(x, y).cwiseMax(0.0f).cwiseMin(1.0f);
      row[3 * x] = c.x();
      row[3 * x + 1] = c.y();
      row[3 * x + 2] = c.z();
    }
  });
  return rgb;
}

float smooth(float t) { return t * t * (3.0f - 2.0f * t); }

Vector3f hsv(float h, float s, float v) {
  h = h - std::floor(h);
  const float k = h * 6.0f;
  const int sector = static_cast<int>(k) % 6;
  const float f = k - std::floor(k);
  const float p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  switch (sector) {
    case 0: return {v, t, p};
    case 1: return {q, v, p};
    case 2: return {p, v, t};
    case 3: return {p, q, v};
    case 4: return {t, p, v};
    default: return {v, p, q};
  }
}

Vector3f randomColour(Rng& rng, float min_value = 0.2f) {
  return hsv(static_cast<float>(rng.uniform()), static_cast<float>(rng.uniform(0.3, 1.0)),
             static_cast<float>(rng.uniform(min_value, 1.0)));
}

}  // namespace

Texture::Texture(int width, int height, std::vector<float> level0, double texel_m, bool repeat)
    : texel_m_(texel_m), repeat_(repeat) {
  auto power_of_two = [](int n) { return n > 0 && (n & (n - 1)) == 0; };
  if (repeat && (!power_of_two(width) || !power_of_two(height)))
    fail("synth: a repeating texture needs power-of-two sizes, got {}x{}", width, height);
  if (level0.size() != static_cast<std::size_t>(width) * height * 3)
    fail("synth: texture data holds {} values, expected {}x{}x3", level0.size(), width, height);
  levels_.push_back({width, height, 1.0, std::move(level0)});
  while (levels_.back().width % 2 == 0 && levels_.back().height % 2 == 0 && levels_.back().width >= 2 &&
         levels_.back().height >= 2) {
    const Level& fine = levels_.back();
    Level coarse{fine.width / 2, fine.height / 2, 1.0, {}};
    coarse.rgb.resize(static_cast<std::size_t>(coarse.width) * coarse.height * 3);
    for (int y = 0; y < coarse.height; ++y)
      for (int x = 0; x < coarse.width; ++x)
        for (int c = 0; c < 3; ++c) {
          auto at = [&](int fx, int fy) { return fine.rgb[(static_cast<std::size_t>(fy) * fine.width + fx) * 3 + c]; };
          coarse.rgb[(static_cast<std::size_t>(y) * coarse.width + x) * 3 + c] =
              0.25f * (at(2 * x, 2 * y) + at(2 * x + 1, 2 * y) + at(2 * x, 2 * y + 1) + at(2 * x + 1, 2 * y + 1));
        }
    levels_.push_back(std::move(coarse));
  }
  for (std::size_t l = 0; l < levels_.size(); ++l) levels_[l].inv_texel = 1.0 / (texel_m_ * std::ldexp(1.0, static_cast<int>(l)));
}

FractalNoise::FractalNoise(int period, int octaves, std::uint64_t seed, double gain) {
  if (period < 1 || (period & (period - 1)) != 0) fail("synth: noise period {} is not a power of two", period);
  double amplitude = 1, norm = 0;
  for (int o = 0; o < octaves; ++o) {
    Octave octave;
    octave.period = period << o;
    octave.frequency = std::ldexp(1.0, o);
    octave.amplitude = static_cast<float>(amplitude);
    octave.lattice.resize(static_cast<std::size_t>(octave.period) * octave.period);
    const std::uint64_t octave_seed = hashOf(seed, static_cast<std::uint64_t>(o));
    for (std::size_t i = 0; i < octave.lattice.size(); ++i) octave.lattice[i] = static_cast<float>(uniform01(hashOf(octave_seed, i)));
    octaves_.push_back(std::move(octave));
    norm += amplitude;
    amplitude *= gain;
  }
  for (auto& octave : octaves_) octave.amplitude /= static_cast<float>(norm);
}

float FractalNoise::operator()(double x, double y) const {
  float sum = 0;
  for (const Octave& o : octaves_) {
    const double ox = x * o.frequency, oy = y * o.frequency;
    const double fx = std::floor(ox), fy = std::floor(oy);
    const int mask = o.period - 1;
    const int ix = static_cast<int>(static_cast<long long>(fx) & mask), iy = static_cast<int>(static_cast<long long>(fy) & mask);
    const int ix1 = (ix + 1) & mask, iy1 = (iy + 1) & mask;
    const float tx = smooth(static_cast<float>(ox - fx)), ty = smooth(static_cast<float>(oy - fy));
    const float* row0 = o.lattice.data() + static_cast<std::size_t>(iy) * o.period;
    const float* row1 = o.lattice.data() + static_cast<std::size_t>(iy1) * o.period;
    const float a = row0[ix] + (row0[ix1] - row0[ix]) * tx;
    const float b = row1[ix] + (row1[ix1] - row1[ix]) * tx;
    sum += o.amplitude * (a + (b - a) * ty);
  }
  return sum;
}

Texture plasterTexture(std::uint64_t seed, const Vector3f& colour, float contrast, double texel_m) {
  const int n = 512;
  const FractalNoise coarse_noise(8, 5, seed), fine_noise(64, 2, hashOf(seed, 99));
  return Texture(n, n, paint(n, n, [&](int x, int y) {
                   const float coarse = coarse_noise(x * 8.0 / n, y * 8.0 / n);
                   const float fine = fine_noise(x * 64.0 / n, y * 64.0 / n);
                   return Vector3f(colour * (1.0f + contrast * (2.0f * coarse - 1.0f) + 0.3f * contrast * (fine - 0.5f)));
                 }),
                 texel_m, true);
}

Texture plankTexture(std::uint64_t seed, double texel_m) {
  const int n = 512, planks = 4;  // planks run along x; 4 per tile across y
  const int plank_width = n / planks;
  Rng rng(seed);
  std::vector<Vector3f> tint(planks);
  std::vector<int> joint(planks);
  std::vector<FractalNoise> grain_noise;
  for (int i = 0; i < planks; ++i) {
    grain_noise.emplace_back(4, 4, hashOf(seed, i));
    tint[i] = Vector3f(0.55f, 0.36f, 0.2f) * static_cast<float>(rng.uniform(0.75, 1.15));
    joint[i] = rng.index(n);
  }
  return Texture(n, n, paint(n, n, [&](int x, int y) {
                   const int p = y / plank_width;
                   const int in_plank = y % plank_width;
                   const float grain = grain_noise[p](x * 4.0 / n, y * 64.0 / n);
                   Vector3f c = tint[p] * (0.75f + 0.5f * grain);
                   const int dx = wrapIndex(x - joint[p], n);
                   if (in_plank < 2 || dx < 2) c *= 0.45f;  // gaps between boards
                   return c;
                 }),
                 texel_m, true);
}

Texture wallpaperTexture(std::uint64_t seed, double texel_m) {
  const int n = 512, stripes = 16;
  Rng rng(seed);
  const Vector3f a = randomColour(rng, 0.6f) * 0.5f + Vector3f::Constant(0.4f);
  const Vector3f b = randomColour(rng, 0.5f) * 0.6f + Vector3f::Constant(0.25f);
  const FractalNoise stripe_noise(16, 3, seed);
  return Texture(n, n, paint(n, n, [&](int x, int y) {
                   const int period = n / stripes;
                   const int phase = x % period;
                   const float noise = stripe_noise(x * 16.0 / n, y * 16.0 / n);
                   Vector3f c = phase < period / 2 ? a : b;
                   if (phase == period / 2 || phase == 0) c *= 0.8f;
                   // A small repeating motif (diamonds) in the light stripes.
                   const int my = y % period;
                   if (phase < period / 2 && std::abs(phase - period / 4) + std::abs(my - period / 2) < period / 6)
                     c = b * 0.9f;
                   return Vector3f(c * (0.9f + 0.2f * noise));
                 }),
                 texel_m, true);
}

Texture woodTexture(std::uint64_t seed, const Vector3f& colour, double texel_m) {
  const int n = 512;
  const FractalNoise warp_noise(4, 3, seed), fine_noise(8, 2, hashOf(seed, 7));
  return Texture(n, n, paint(n, n, [&](int x, int y) {
                   const float warp = warp_noise(x * 4.0 / n, y * 4.0 / n);
                   const float rings = 0.5f + 0.5f * std::sin(static_cast<float>(y) * 0.15f + 12.0f * warp);
                   const float fine = fine_noise(x * 8.0 / n, y * 128.0 / n);
                   return Vector3f(colour * (0.7f + 0.35f * rings + 0.2f * (fine - 0.5f)));
                 }),
                 texel_m, true);
}

Texture cardboardTexture(std::uint64_t seed, double texel_m) {
  const int n = 256;
  Rng rng(seed);
  // A few printed marks (labels, arrows as bars) on the cardboard.
  struct Mark {
    int x0, y0, x1, y1;
    Vector3f colour;
  };
  std::vector<Mark> marks;
  for (int i = 0; i < 6; ++i) {
    const int x = rng.index(n), y = rng.index(n), w = 8 + rng.index(60), h = 4 + rng.index(30);
    marks.push_back({x, y, x + w, y + h, rng.uniform() < 0.5 ? Vector3f(0.1f, 0.1f, 0.1f) : randomColour(rng)});
  }
  const FractalNoise board_noise(16, 4, seed);
  return Texture(n, n, paint(n, n, [&](int x, int y) {
                   const float noise = board_noise(x * 16.0 / n, y * 16.0 / n);
                   Vector3f c = Vector3f(0.66f, 0.5f, 0.32f) * (0.85f + 0.3f * noise);
                   for (const auto& m : marks)
                     if (x >= m.x0 && x < m.x1 && y >= m.y0 && y < m.y1) c = m.colour;
                   return c;
                 }),
                 texel_m, true);
}

Texture booksTexture(std::uint64_t seed, double texel_m) {
  const int n = 256;
  Rng rng(seed);
  // Book spines of random width along x, each with its own colour and a light title band.
  std::vector<int> edge{0};
  std::vector<Vector3f> colour;
  while (edge.back() < n) {
    edge.push_back(std::min(n, edge.back() + 8 + rng.index(20)));
    colour.push_back(randomColour(rng, 0.25f));
  }
  std::vector<int> band(colour.size());
  const FractalNoise spine_noise(32, 2, seed);
  for (auto& b : band) b = 40 + rng.index(150);
  return Texture(n, n, paint(n, n, [&](int x, int y) {
                   std::size_t i = 0;
                   while (edge[i + 1] <= x) ++i;
                   Vector3f c = colour[i];
                   if (y > band[i] && y < band[i] + 14) c = Vector3f(0.9f, 0.85f, 0.6f);
                   if (x == edge[i]) c *= 0.5f;
                   return Vector3f(c * (0.9f + 0.2f * spine_noise(x * 32.0 / n, y * 32.0 / n)));
                 }),
                 texel_m, true);
}

Texture rugTexture(std::uint64_t seed, double texel_m) {
  const int w = 512, h = 384;
  Rng rng(seed);
  const Vector3f a = randomColour(rng, 0.4f), b = randomColour(rng, 0.3f), border = randomColour(rng, 0.2f);
  const FractalNoise fibre_noise(64, 2, seed);
  return Texture(w, h, paint(w, h, [&](int x, int y) {
                   const int cell = 32;
                   const bool check = ((x / cell) + (y / cell)) % 2 == 0;
                   Vector3f c = check ? a : b;
                   if (x < 24 || y < 24 || x >= w - 24 || y >= h - 24) c = border;
                   const float fibre = fibre_noise(x * 64.0 / w, y * 48.0 / h);
                   return Vector3f(c * (0.8f + 0.4f * fibre));
                 }),
                 texel_m, false);
}

Texture paintedTexture(std::uint64_t seed, const Vector3f& colour, double texel_m) {
  const int n = 256;
  const FractalNoise paint_noise(8, 4, seed);
  return Texture(n, n, paint(n, n, [&](int x, int y) {
                   const float noise = paint_noise(x * 8.0 / n, y * 8.0 / n);
                   return Vector3f(colour * (0.8f + 0.4f * noise));
                 }),
                 texel_m, true);
}

Texture posterTexture(std::uint64_t seed, int width, int height, double texel_m) {
  Rng rng(seed);
  const Vector3f top = randomColour(rng, 0.5f), bottom = randomColour(rng, 0.3f);
  std::vector<float> rgb(static_cast<std::size_t>(width) * height * 3);
  auto put = [&](int x, int y, const Vector3f& c) {
    if (x < 0 || y < 0 || x >= width || y >= height) return;
    float* p = rgb.data() + (static_cast<std::size_t>(y) * width + x) * 3;
    p[0] = c.x(), p[1] = c.y(), p[2] = c.z();
  };
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const float s = static_cast<float>(y) / height;
      put(x, y, top * (1 - s) + bottom * s);
    }
  // Large-to-small random shapes: the big ones give the coarse structure a tracker's pyramid sees first, the
  // small ones the fine detail.
  const int shapes = 90;
  for (int i = 0; i < shapes; ++i) {
    const double scale = std::min(width, height) * (0.25 * std::pow(0.97, i) + 0.01);
    const double cx = rng.uniform(0, width), cy = rng.uniform(0, height);
    const double r = scale * rng.uniform(0.4, 1.0);
    const double angle = rng.uniform(0, 3.14159265);
    const double aspect = rng.uniform(0.3, 1.0);
    const Vector3f colour = randomColour(rng);
    const int kind = rng.index(4);
    const int x0 = static_cast<int>(cx - r) - 1, x1 = static_cast<int>(cx + r) + 1;
    const int y0 = static_cast<int>(cy - r) - 1, y1 = static_cast<int>(cy + r) + 1;
    const double ca = std::cos(angle), sa = std::sin(angle);
    for (int y = std::max(0, y0); y <= std::min(height - 1, y1); ++y)
      for (int x = std::max(0, x0); x <= std::min(width - 1, x1); ++x) {
        const double dx = x + 0.5 - cx, dy = y + 0.5 - cy;
        const double lx = ca * dx + sa * dy, ly = -sa * dx + ca * dy;
        bool inside = false;
        switch (kind) {
          case 0: inside = dx * dx + dy * dy < r * r; break;                                   // disc
          case 1: inside = std::abs(lx) < r && std::abs(ly) < r * aspect; break;               // rectangle
          case 2: {                                                                            // ring
            const double d2 = dx * dx + dy * dy;
            inside = d2 < r * r && d2 > r * r * 0.45;
            break;
          }
          default: inside = ly > -r * 0.5 && ly < r && std::abs(lx) < (r - ly) * 0.58; break;  // triangle
        }
        if (inside) put(x, y, colour);
      }
  }
  // Blocks of "text": rows of short dark dashes, a few texels tall.
  for (int block = 0; block < 10; ++block) {
    const int bx = rng.index(width), by = rng.index(height);
    const int rows = 3 + rng.index(6), row_height = 4 + rng.index(4), line_width = 60 + rng.index(160);
    const Vector3f ink = rng.uniform() < 0.6 ? Vector3f(0.05f, 0.05f, 0.08f) : Vector3f(0.95f, 0.95f, 0.9f);
    for (int r = 0; r < rows; ++r) {
      int x = bx;
      while (x < bx + line_width) {
        const int word = 3 + rng.index(12);
        for (int yy = 0; yy < row_height - 2; ++yy)
          for (int xx = 0; xx < word; ++xx)
            if (rng.uniform() < 0.7) put(x + xx, by + r * row_height * 2 + yy, ink);
        x += word + 3;
      }
    }
  }
  // High-frequency detail everywhere (paper grain / halftone).
  const FractalNoise grain_noise(512, 2, hashOf(seed, 1234));  // 512 cells span 1536 texels: no visible repeat
  parallelFor(0, height, [&](int y) {
    for (int x = 0; x < width; ++x) {
      const float g = grain_noise(x / 3.0, y / 3.0);
      float* p = rgb.data() + (static_cast<std::size_t>(y) * width + x) * 3;
      for (int c = 0; c < 3; ++c) p[c] = std::clamp(p[c] * (0.85f + 0.3f * g), 0.0f, 1.0f);
    }
  });
  return Texture(width, height, std::move(rgb), texel_m, false);
}

}  // namespace rgbdslam::synth::detail
