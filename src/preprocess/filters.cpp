// Edge-preserving filters (seed 000, Sect. 3.1 / 4.1): median, bilateral, guided image filter.
#include "rgbdslam/preprocess/filters.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <string_view>
#include <vector>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"
#include "rgbdslam/preprocess/colour.h"

namespace rgbdslam {
namespace {

constexpr int kMaxMedianSize = 11;

void checkMedianSize(int size) {
  if (size < 3 || size > kMaxMedianSize || size % 2 == 0)
    fail("median filter: size {} is not an odd window size in 3..{}", size, kMaxMedianSize);
}

std::uint8_t toByte(float x) { return std::uint8_t(std::clamp(x, 0.0f, 255.0f) + 0.5f); }

/// Window sums of C channels over the clipped (2r+1)^2 window centred at each pixel of rows
/// [v_begin, v_end): the box filter of the guided filter. Equivalent to differences of a summed-area table
/// (integral image) but computed as running sums -- a sum per image column slid down the rows, then a
/// running sum along each row -- so the cost is O(1) per pixel whatever r, and only one row of column sums
/// is held. Double precision: the guided filter forms variances as E[x^2] - E[x]^2 of depths of metres,
/// which float sums cannot resolve at millimetre noise. values(u, y, out) writes the C channel values of
/// pixel (u, y), for rows y in [v_begin - r, v_end + r) within the image; emit(u, v, sums) receives the
/// C window sums.
template <int C, class Values, class Emit>
void boxSumRows(int w, int h, int r, int v_begin, int v_end, Values&& values, Emit&& emit) {
  thread_local std::vector<double> column;  // reused: fresh multi-megabyte buffers cost page faults per call
  column.assign(static_cast<std::size_t>(C) * w, 0.0);
  auto accumulate_row = [&](int y, double sign) {
    double value[C];
    for (int u = 0; u < w; ++u) {
      values(u, y, value);
      for (int c = 0; c < C; ++c) column[std::size_t(u) * C + c] += sign * value[c];
    }
  };
  for (int y = std::max(0, v_begin - r); y < std::min(h, v_begin + r); ++y) accumulate_row(y, 1.0);
  for (int v = v_begin; v < v_end; ++v) {
    if (v + r < h) accumulate_row(v + r, 1.0);
    if (v > v_begin && v - r - 1 >= 0) accumulate_row(v - r - 1, -1.0);  // rows before v_begin - r never entered
    double run[C] = {};
    for (int u = 0; u < std::min(r, w); ++u)
      for (int c = 0; c < C; ++c) run[c] += column[std::size_t(u) * C + c];
    for (int u = 0; u < w; ++u) {
      if (u + r < w)
        for (int c = 0; c < C; ++c) run[c] += column[std::size_t(u + r) * C + c];
      if (u - r - 1 >= 0)
        for (int c = 0; c < C; ++c) run[c] -= column[std::size_t(u - r - 1) * C + c];
      emit(u, v, run);
    }
  }
}

/// He et al. 2010, Algorithm 1, on pixel accessors: guide(u, v) and input(u, v) give I and p, valid(u, v)
/// says which pixels exist, store(u, v, q) receives the output at valid pixels. Parallel over bands of
/// rows; each band first fits the window models (a_k, b_k) of its rows plus r rows either side, then
/// averages them, so no image-sized intermediate is allocated.
template <class Guide, class Input, class Valid, class Store>
void guidedFilterCore(int w, int h, int r, float eps, Guide&& guide, Input&& input, Valid&& valid, Store&& store) {
  constexpr int kBandRows = 32;
  parallelFor(0, (h + kBandRows - 1) / kBandRows, [&](int band) {
    const int v_begin = band * kBandRows, v_end = std::min(h, v_begin + kBandRows);
    const int m_begin = std::max(0, v_begin - r), m_end = std::min(h, v_end + r);  // rows of models needed
    struct Model {
      float a = 0, b = 0, defined = 0;
    };
    thread_local std::vector<Model> models;
    models.assign(std::size_t(m_end - m_begin) * w, Model{});
    auto model = [&](int u, int v) -> Model& { return models[std::size_t(v - m_begin) * w + u]; };
    // Steps 1-3: per-window linear model p ~ a_k I + b_k from the window sums of 1, I, p, I^2, I p over the
    // valid pixels.
    boxSumRows<5>(
        w, h, r, m_begin, m_end,
        [&](int u, int v, double* out) {
          if (!valid(u, v)) {
            out[0] = out[1] = out[2] = out[3] = out[4] = 0.0;
            return;
          }
          const double i = guide(u, v), p = input(u, v);
          out[0] = 1.0, out[1] = i, out[2] = p, out[3] = i * i, out[4] = i * p;
        },
        [&](int u, int v, const double* sum) {
          if (sum[0] < 0.5) return;  // no valid pixel in this window: no model
          const double mean_i = sum[1] / sum[0], mean_p = sum[2] / sum[0];
          const double var_i = std::max(sum[3] / sum[0] - mean_i * mean_i, 0.0);
          const double cov_ip = sum[4] / sum[0] - mean_i * mean_p;
          const double a_k = cov_ip / (var_i + eps);
          model(u, v) = {float(a_k), float(mean_p - a_k * mean_i), 1.0f};
        });
    // Steps 4-5: average the models of all windows covering a pixel, q = mean_a I + mean_b.
    boxSumRows<3>(
        w, h, r, v_begin, v_end,
        [&](int u, int v, double* out) {
          const Model& m = model(u, v);
          out[0] = m.defined, out[1] = m.a, out[2] = m.b;
        },
        [&](int u, int v, const double* sum) {
          // sum[0] >= 1 at a valid pixel: the window centred there holds that pixel.
          if (valid(u, v)) store(u, v, float((sum[1] * guide(u, v) + sum[2]) / sum[0]));
        });
  });
}

/// Huang's (1979) running-histogram median of 8-bit values along one row: O(r) per pixel instead of a
/// selection over (2r+1)^2 values. rank = (n - 1) / 2 of the n values in the clipped window.
class RunningMedian {
 public:
  void add(std::uint8_t x) { ++hist_[x], ++n_, below_ += x < median_; }
  void remove(std::uint8_t x) { --hist_[x], --n_, below_ -= x < median_; }
  std::uint8_t median() {
    const int rank = (n_ - 1) / 2;  // the median is the smallest m with (count of values <= m) > rank
    while (below_ > rank) below_ -= hist_[--median_];
    while (below_ + hist_[median_] <= rank) below_ += hist_[median_++];
    return std::uint8_t(median_);
  }

 private:
  std::array<int, 256> hist_{};
  int n_ = 0, median_ = 0, below_ = 0;  // below_: count of values < median_
};

std::vector<std::string_view> splitChain(std::string_view chain) {
  std::vector<std::string_view> parts;
  std::size_t start = 0;
  while (true) {
    const std::size_t plus = chain.find('+', start);
    parts.push_back(chain.substr(start, plus == std::string_view::npos ? std::string_view::npos : plus - start));
    if (plus == std::string_view::npos) return parts;
    start = plus + 1;
  }
}

void checkChain(std::string_view channel, const std::string& chain) {
  for (std::string_view name : splitChain(chain))
    if (name != "none" && name != "median" && name != "bilateral" && name != "guided")
      fail("edge-preserving filter: unknown {} filter '{}' in '{}' (expected none, median, bilateral, guided, "
           "or a '+'-joined chain such as median+guided)",
           channel, name, chain);
}

}  // namespace

// ---- Median ---------------------------------------------------------------------------------------------

DepthImage medianFilterDepth(const DepthImage& depth, int size) {
  checkMedianSize(size);
  const int w = depth.width(), h = depth.height(), r = size / 2;
  DepthImage out(w, h, 0.0f);
  parallelFor(0, h, [&](int v) {
    std::array<float, kMaxMedianSize * kMaxMedianSize> window;
    const int v0 = std::max(v - r, 0), v1 = std::min(v + r, h - 1);
    for (int u = 0; u < w; ++u) {
      if (!validDepth(depth(u, v))) continue;
      const int u0 = std::max(u - r, 0), u1 = std::min(u + r, w - 1);
      int n = 0;
      for (int y = v0; y <= v1; ++y) {
        const float* row = depth.row(y);
        for (int x = u0; x <= u1; ++x)
          if (validDepth(row[x])) window[n++] = row[x];
      }
      float* lower_median = window.data() + (n - 1) / 2;
      std::nth_element(window.data(), lower_median, window.data() + n);
      out(u, v) = *lower_median;
    }
  });
  return out;
}

ColourImage medianFilterColour(const ColourImage& colour, int size) {
  checkMedianSize(size);
  const int w = colour.width(), h = colour.height(), r = size / 2;
  ColourImage out(w, h);
  parallelFor(0, h, [&](int v) {
    const int v0 = std::max(v - r, 0), v1 = std::min(v + r, h - 1);
    RunningMedian median[3];
    auto update_column = [&](int x, bool add) {
      for (int y = v0; y <= v1; ++y) {
        const Rgb8 c = colour(x, y);
        if (add) median[0].add(c.r), median[1].add(c.g), median[2].add(c.b);
        else median[0].remove(c.r), median[1].remove(c.g), median[2].remove(c.b);
      }
    };
    for (int x = 0; x < std::min(r, w); ++x) update_column(x, true);
    for (int u = 0; u < w; ++u) {
      if (u + r < w) update_column(u + r, true);
      if (u - r - 1 >= 0) update_column(u - r - 1, false);
      out(u, v) = {median[0].median(), median[1].median(), median[2].median()};
    }
  });
  return out;
}

// ---- Bilateral ------------------------------------------------------------------------------------------

ColourImage bilateralFilterColour(const ColourImage& colour, const ColourBilateralOptions& options) {
  if (options.radius <= 0) return colour;
  if (!(options.sigma_space > 0.0f) || !(options.sigma_colour > 0.0f))
    fail("colour bilateral filter: sigma_space {} and sigma_colour {} must be positive", options.sigma_space,
         options.sigma_colour);
  const int w = colour.width(), h = colour.height(), r = options.radius, side = 2 * r + 1;
  std::vector<float> spatial(side * side);
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx)
      spatial[(dy + r) * side + dx + r] =
          std::exp(-float(dx * dx + dy * dy) / (2.0f * options.sigma_space * options.sigma_space));
  // exp(-|c - c0|^2 / 2 sigma^2) factors into one term per channel: three lookups instead of an exp per tap.
  std::array<float, 256> range;
  for (int d = 0; d < 256; ++d)
    range[d] = std::exp(-float(d * d) / (2.0f * options.sigma_colour * options.sigma_colour));
  ColourImage out(w, h);
  parallelFor(0, h, [&](int v) {
    for (int u = 0; u < w; ++u) {
      const Rgb8 c0 = colour(u, v);
      float sum_r = 0, sum_g = 0, sum_b = 0, weight = 0;
      for (int dy = std::max(-r, -v); dy <= std::min(r, h - 1 - v); ++dy) {
        const Rgb8* row = colour.row(v + dy);
        const float* sw = &spatial[(dy + r) * side + r];
        for (int dx = std::max(-r, -u); dx <= std::min(r, w - 1 - u); ++dx) {
          const Rgb8 c = row[u + dx];
          const float wgt = sw[dx] * range[std::abs(c.r - c0.r)] * range[std::abs(c.g - c0.g)] *
                            range[std::abs(c.b - c0.b)];
          sum_r += wgt * c.r, sum_g += wgt * c.g, sum_b += wgt * c.b;
          weight += wgt;
        }
      }
      out(u, v) = {toByte(sum_r / weight), toByte(sum_g / weight), toByte(sum_b / weight)};  // weight >= 1
    }
  });
  return out;
}

// ---- Guided filter --------------------------------------------------------------------------------------

GreyImage guidedFilter(const GreyImage& input, const GreyImage& guide, const GreyImage* valid, int radius,
                       float eps) {
  const int w = input.width(), h = input.height();
  if (guide.width() != w || guide.height() != h || (valid && (valid->width() != w || valid->height() != h)))
    fail("guided filter: input {}x{}, guide {}x{}{}: sizes differ", w, h, guide.width(), guide.height(),
         valid ? fmt::format(", mask {}x{}", valid->width(), valid->height()) : std::string());
  if (radius < 1) fail("guided filter: radius {} must be at least 1", radius);
  if (!(eps > 0.0f)) fail("guided filter: eps {} must be positive", eps);
  GreyImage out(w, h, 0.0f);
  guidedFilterCore(
      w, h, radius, eps, [&](int u, int v) { return guide(u, v); }, [&](int u, int v) { return input(u, v); },
      [&](int u, int v) { return valid == nullptr || validDepth((*valid)(u, v)); },
      [&](int u, int v, float q) { out(u, v) = q; });
  return out;
}

DepthImage guidedFilterDepth(const DepthImage& depth, const GreyImage* guide, int radius, float eps) {
  if (radius < 1) fail("depth guided filter: radius {} must be at least 1", radius);
  if (!(eps > 0.0f)) fail("depth guided filter: eps {} must be positive", eps);
  if (guide && (guide->width() != depth.width() || guide->height() != depth.height()))
    fail("depth guided filter: depth {}x{} but guide {}x{}", depth.width(), depth.height(), guide->width(),
         guide->height());
  DepthImage out(depth.width(), depth.height(), 0.0f);
  auto valid = [&](int u, int v) { return validDepth(depth(u, v)); };
  auto input = [&](int u, int v) { return depth(u, v); };
  // Next to a hole the linear model can in principle extrapolate to <= 0: such a pixel becomes invalid
  // rather than a measurement behind the camera.
  auto store = [&](int u, int v, float q) { out(u, v) = q > 0.0f ? q : 0.0f; };
  if (guide)
    guidedFilterCore(depth.width(), depth.height(), radius, eps, [&](int u, int v) { return (*guide)(u, v); }, input,
                     valid, store);
  else
    guidedFilterCore(depth.width(), depth.height(), radius, eps, input, input, valid, store);
  return out;
}

ColourImage guidedFilterColour(const ColourImage& colour, const ColourGuidedOptions& options) {
  if (options.guide != "self" && options.guide != "grey")
    fail("colour guided filter: unknown guide '{}' (expected self or grey)", options.guide);
  if (options.radius < 1) fail("colour guided filter: radius {} must be at least 1", options.radius);
  if (!(options.eps > 0.0f)) fail("colour guided filter: eps {} must be positive", options.eps);
  ColourImage out(colour.width(), colour.height());
  auto all = [](int, int) { return true; };
  auto grey = [&](int u, int v) { return greyValue(colour(u, v)); };
  for (std::uint8_t Rgb8::*channel : {&Rgb8::r, &Rgb8::g, &Rgb8::b}) {
    auto input = [&](int u, int v) { return colour(u, v).*channel * (1.0f / 255.0f); };
    auto store = [&](int u, int v, float q) { out(u, v).*channel = toByte(q * 255.0f); };
    if (options.guide == "grey")
      guidedFilterCore(colour.width(), colour.height(), options.radius, options.eps, grey, input, all, store);
    else
      guidedFilterCore(colour.width(), colour.height(), options.radius, options.eps, input, input, all, store);
  }
  return out;
}

// ---- Per-channel selection ------------------------------------------------------------------------------

void validate(const EdgePreservingOptions& o) {
  checkChain("depth", o.depth);
  checkChain("colour", o.colour);
  checkMedianSize(o.median_size);
  if (o.depth_bilateral.radius < 0 || !(o.depth_bilateral.sigma_space > 0.0f) ||
      !(o.depth_bilateral.sigma_depth > 0.0f))
    fail("depth bilateral filter: radius {} must be >= 0 and sigma_space {}, sigma_depth {} positive",
         o.depth_bilateral.radius, o.depth_bilateral.sigma_space, o.depth_bilateral.sigma_depth);
  if (o.colour_bilateral.radius < 0 || !(o.colour_bilateral.sigma_space > 0.0f) ||
      !(o.colour_bilateral.sigma_colour > 0.0f))
    fail("colour bilateral filter: radius {} must be >= 0 and sigma_space {}, sigma_colour {} positive",
         o.colour_bilateral.radius, o.colour_bilateral.sigma_space, o.colour_bilateral.sigma_colour);
  if (o.depth_guided.guide != "self" && o.depth_guided.guide != "grey")
    fail("depth guided filter: unknown guide '{}' (expected self or grey)", o.depth_guided.guide);
  if (o.colour_guided.guide != "self" && o.colour_guided.guide != "grey")
    fail("colour guided filter: unknown guide '{}' (expected self or grey)", o.colour_guided.guide);
  if (o.depth_guided.radius < 1 || o.colour_guided.radius < 1)
    fail("guided filter: radius (depth {}, colour {}) must be at least 1", o.depth_guided.radius,
         o.colour_guided.radius);
  if (!(o.depth_guided.eps_self > 0.0f) || !(o.depth_guided.eps_grey > 0.0f) || !(o.colour_guided.eps > 0.0f))
    fail("guided filter: eps (depth self {}, depth grey {}, colour {}) must be positive", o.depth_guided.eps_self,
         o.depth_guided.eps_grey, o.colour_guided.eps);
}

void applyEdgePreservingFilters(RgbdFrame& frame, const EdgePreservingOptions& options) {
  validate(options);
  if (!frame.colour.empty())
    for (std::string_view name : splitChain(options.colour)) {
      if (name == "median") frame.colour = medianFilterColour(frame.colour, options.median_size);
      if (name == "bilateral") frame.colour = bilateralFilterColour(frame.colour, options.colour_bilateral);
      if (name == "guided") frame.colour = guidedFilterColour(frame.colour, options.colour_guided);
    }
  for (std::string_view name : splitChain(options.depth)) {
    if (name == "median") frame.depth = medianFilterDepth(frame.depth, options.median_size);
    if (name == "bilateral") frame.depth = bilateralFilterDepth(frame.depth, options.depth_bilateral);
    if (name == "guided") {
      if (options.depth_guided.guide == "self") {
        frame.depth = guidedFilterDepth(frame.depth, nullptr, options.depth_guided.radius, options.depth_guided.eps_self);
        continue;
      }
      if (frame.colour.width() != frame.depth.width() || frame.colour.height() != frame.depth.height())
        fail("depth guided filter with guide 'grey' (frame {}): needs a registered colour image of the depth's "
             "size {}x{}, got {}x{}",
             frame.index, frame.depth.width(), frame.depth.height(), frame.colour.width(), frame.colour.height());
      const GreyImage grey = greyImage(frame.colour);
      frame.depth = guidedFilterDepth(frame.depth, &grey, options.depth_guided.radius, options.depth_guided.eps_grey);
    }
  }
}

}  // namespace rgbdslam
