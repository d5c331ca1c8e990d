#pragma once
// Counter-based randomness: every draw is a hash of its coordinates, so images do not depend on the order
// in which threads visit pixels, and std:: distributions (whose output differs between standard libraries)
// are never used.
#include <cmath>
#include <cstdint>

namespace rgbdslam::synth::detail {

/// SplitMix64's finaliser (Steele, Lea & Flood 2014): a bijective 64-bit mixer.
inline std::uint64_t mix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}
inline std::uint64_t hashOf(std::uint64_t a, std::uint64_t b) { return mix64(a ^ mix64(b)); }
inline std::uint64_t hashOf(std::uint64_t a, std::uint64_t b, std::uint64_t c) { return hashOf(hashOf(a, b), c); }
inline std::uint64_t hashOf(std::uint64_t a, std::uint64_t b, std::uint64_t c, std::uint64_t d) {
  return hashOf(hashOf(a, b, c), d);
}

/// Uniform in [0, 1).
inline double uniform01(std::uint64_t h) { return static_cast<double>(h >> 11) * 0x1.0p-53; }
/// Standard normal by Box-Muller from two uniforms derived from h.
inline double gaussian(std::uint64_t h) {
  const double u1 = (static_cast<double>(mix64(h) >> 11) + 1.0) * 0x1.0p-53;  // (0, 1]
  const double u2 = uniform01(mix64(h ^ 0xD1B54A32D192ED03ull));
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

/// A sequential generator for building scenes and trajectories.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : state_(mix64(seed)) {}
  std::uint64_t next() { return mix64(state_ += 0x9E3779B97F4A7C15ull); }
  double uniform() { return uniform01(next()); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  double gaussian() { return detail::gaussian(next()); }
  int index(int n) { return static_cast<int>(uniform() * n) % n; }

 private:
  std::uint64_t state_;
};

}  // namespace rgbdslam::synth::detail
