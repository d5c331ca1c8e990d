#pragma once
// A minimal owning, row-major image. Plain storage so kernels can take raw pointers.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace rgbdslam {

struct Rgb8 {
  std::uint8_t r = 0, g = 0, b = 0;
  friend bool operator==(const Rgb8&, const Rgb8&) = default;
};

template <class T>
class Image {
 public:
  using value_type = T;

  Image() = default;
  Image(int width, int height, const T& fill = T{})
      : width_(width), height_(height), pixels_(static_cast<std::size_t>(width) * height, fill) {}

  int width() const { return width_; }
  int height() const { return height_; }
  std::size_t size() const { return pixels_.size(); }
  bool empty() const { return pixels_.empty(); }
  bool inside(int u, int v) const { return u >= 0 && v >= 0 && u < width_ && v < height_; }

  T& operator()(int u, int v) { return pixels_[static_cast<std::size_t>(v) * width_ + u]; }
  const T& operator()(int u, int v) const { return pixels_[static_cast<std::size_t>(v) * width_ + u]; }
  T& operator[](std::size_t i) { return pixels_[i]; }
  const T& operator[](std::size_t i) const { return pixels_[i]; }

  T* data() { return pixels_.data(); }
  const T* data() const { return pixels_.data(); }
  T* row(int v) { return pixels_.data() + static_cast<std::size_t>(v) * width_; }
  const T* row(int v) const { return pixels_.data() + static_cast<std::size_t>(v) * width_; }

  void fill(const T& value) { std::fill(pixels_.begin(), pixels_.end(), value); }
  /// Makes the image width x height, every pixel `fill`, unless it has that size already: then it is left as it
  /// is, so a per-frame buffer keeps its storage. True when it was made anew.
  bool ensureSize(int width, int height, const T& fill = T{}) {
    if (width == width_ && height == height_) return false;
    *this = Image(width, height, fill);
    return true;
  }

 private:
  int width_ = 0;
  int height_ = 0;
  std::vector<T> pixels_;
};

/// Depth in metres; 0 marks "no measurement" (never NaN, so comparisons stay cheap and exact).
using DepthImage = Image<float>;
using ColourImage = Image<Rgb8>;
using GreyImage = Image<float>;

inline bool validDepth(float d) { return d > 0.0f; }

}  // namespace rgbdslam
