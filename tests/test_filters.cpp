// Edge-preserving filters (seed 000 Sect. 3.1 / 4.1): every filter keeps depth and colour edges, reduces
// Gaussian noise on a plane, never uses or fills invalid depth; median against a sorting reference, guided
// filter against a naive O(r^2) implementation of He et al. 2010 Algorithm 1; normalised RGB (Eq. 2).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "rgbdslam/core/error.h"
#include "rgbdslam/preprocess/colour.h"
#include "rgbdslam/preprocess/filters.h"

using namespace rgbdslam;

namespace {

constexpr int kW = 64, kH = 48;

struct Case {
  const char* label;
  EdgePreservingOptions options;
};

/// Every depth filter configuration the module offers (the colour channel left alone).
std::vector<Case> depthCases() {
  std::vector<Case> cases;
  auto add = [&](const char* label, const std::string& depth, auto&& tweak) {
    EdgePreservingOptions o;
    o.depth = depth;
    o.colour = "none";
    tweak(o);
    cases.push_back({label, o});
  };
  add("median3", "median", [](EdgePreservingOptions& o) { o.median_size = 3; });
  add("median5", "median", [](EdgePreservingOptions& o) { o.median_size = 5; });
  // 5x5 pinned: BilateralOptions' default radius belongs to the pyramid and may change.
  add("bilateral", "bilateral", [](EdgePreservingOptions& o) { o.depth_bilateral = {2, 2.0f, 0.03f}; });
  add("guided-self", "guided", [](EdgePreservingOptions&) {});
  add("guided-grey", "guided", [](EdgePreservingOptions& o) { o.depth_guided.guide = "grey"; });
  add("median5+guided", "median+guided", [](EdgePreservingOptions& o) { o.median_size = 5; });
  return cases;
}

std::vector<Case> colourCases() {
  std::vector<Case> cases;
  auto add = [&](const char* label, const std::string& colour, auto&& tweak) {
    EdgePreservingOptions o;
    o.depth = "none";
    o.colour = colour;
    tweak(o);
    cases.push_back({label, o});
  };
  add("median3", "median", [](EdgePreservingOptions& o) { o.median_size = 3; });
  add("median5", "median", [](EdgePreservingOptions& o) { o.median_size = 5; });
  add("bilateral", "bilateral", [](EdgePreservingOptions&) {});
  add("guided-self", "guided", [](EdgePreservingOptions&) {});
  add("guided-grey", "guided", [](EdgePreservingOptions& o) { o.colour_guided.guide = "grey"; });
  return cases;
}

const Rgb8 kLeftColour{60, 50, 40}, kRightColour{200, 120, 30};

/// Depth 1 m left of column kW/2, 2 m right of it; the colour changes at the same column.
RgbdFrame stepFrame() {
  RgbdFrame f;
  f.depth = DepthImage(kW, kH);
  f.colour = ColourImage(kW, kH);
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) {
      f.depth(u, v) = u < kW / 2 ? 1.0f : 2.0f;
      f.colour(u, v) = u < kW / 2 ? kLeftColour : kRightColour;
    }
  return f;
}

/// A plane at 1.5 m with N(0, 5 mm) noise and a flat grey-blue colour with N(0, 8 levels) noise.
RgbdFrame noisyPlaneFrame(unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> depth_noise(0.0f, 0.005f), colour_noise(0.0f, 8.0f);
  RgbdFrame f;
  f.depth = DepthImage(kW, kH);
  f.colour = ColourImage(kW, kH);
  auto level = [&](float mean) { return std::uint8_t(std::clamp(mean + colour_noise(rng), 0.0f, 255.0f) + 0.5f); };
  for (std::size_t i = 0; i < f.depth.size(); ++i) {
    f.depth[i] = 1.5f + depth_noise(rng);
    f.colour[i] = {level(100), level(150), level(200)};
  }
  return f;
}

/// Standard deviation of the valid pixels away from the border (the filters clip windows there).
double depthStd(const DepthImage& d) {
  double s = 0, s2 = 0;
  int n = 0;
  for (int v = 5; v < d.height() - 5; ++v)
    for (int u = 5; u < d.width() - 5; ++u)
      if (validDepth(d(u, v))) s += d(u, v), s2 += double(d(u, v)) * d(u, v), ++n;
  return std::sqrt(s2 / n - (s / n) * (s / n));
}

double colourStd(const ColourImage& c) {  // mean over the three channels
  double total = 0;
  for (int ch = 0; ch < 3; ++ch) {
    double s = 0, s2 = 0;
    int n = 0;
    for (int v = 5; v < c.height() - 5; ++v)
      for (int u = 5; u < c.width() - 5; ++u) {
        const double x = ch == 0 ? c(u, v).r : ch == 1 ? c(u, v).g : c(u, v).b;
        s += x, s2 += x * x, ++n;
      }
    total += std::sqrt(s2 / n - (s / n) * (s / n));
  }
  return total / 3;
}

RgbdFrame filtered(RgbdFrame frame, const EdgePreservingOptions& options) {
  applyEdgePreservingFilters(frame, options);
  return frame;
}

}  // namespace

// ---- Depth ----------------------------------------------------------------------------------------------

TEST(DepthFilters, KeepADepthStepEdge) {
  for (const Case& c : depthCases()) {
    SCOPED_TRACE(c.label);
    const DepthImage f = filtered(stepFrame(), c.options).depth;
    double worst = 0;
    for (int v = 0; v < kH; ++v)
      for (int u = 0; u < kW; ++u) worst = std::max(worst, std::abs(double(f(u, v)) - (u < kW / 2 ? 1.0 : 2.0)));
    // A 1 m step; the guided filter's residual at the edge is ~(eps / var) x step, a few millimetres.
    EXPECT_LT(worst, 0.01) << "largest deviation from the step anywhere";
  }
}

TEST(DepthFilters, ReduceGaussianNoiseOnAPlane) {
  const RgbdFrame noisy = noisyPlaneFrame(7);
  const double before = depthStd(noisy.depth);
  ASSERT_NEAR(before, 0.005, 0.0005);
  for (const Case& c : depthCases()) {
    SCOPED_TRACE(c.label);
    const double after = depthStd(filtered(noisy, c.options).depth);
    // Median of n Gaussian samples: std ~ 1.25 sigma / sqrt(n) (0.42 for 3x3, 0.25 for 5x5).
    const double bound = c.options.depth == "median" && c.options.median_size == 3 ? 0.5 : 0.35;
    EXPECT_LT(after / before, bound) << "std " << before << " -> " << after;
    EXPECT_GT(after / before, 0.02) << "suspiciously flat: the filter should not be a constant";
  }
}

TEST(DepthFilters, InvalidPixelsAreNeverUsedAndStayInvalid) {
  std::mt19937 rng(3);
  std::bernoulli_distribution hole(0.25);
  RgbdFrame frame = stepFrame();
  for (std::size_t i = 0; i < frame.depth.size(); ++i)
    if (hole(rng)) frame.depth[i] = 0.0f;
  for (int v = 0; v < kH; ++v) frame.depth(10, v) = 0.0f;  // a whole invalid column too
  for (const Case& c : depthCases()) {
    SCOPED_TRACE(c.label);
    const DepthImage f = filtered(frame, c.options).depth;
    int valid = 0;
    for (int v = 0; v < kH; ++v)
      for (int u = 0; u < kW; ++u) {
        if (!validDepth(frame.depth(u, v))) {
          ASSERT_EQ(f(u, v), 0.0f) << "hole filled at " << u << "," << v;
          continue;
        }
        ++valid;
        // Away from the step every window sees one constant surface: zeros read as depths would drag the
        // result towards 0. (At the step itself a median over a holed window may pick either side.)
        if (std::abs(u - kW / 2) >= 5) {
          ASSERT_NEAR(f(u, v), u < kW / 2 ? 1.0f : 2.0f, 1e-4f) << "at " << u << "," << v;
        }
      }
    EXPECT_GT(valid, kW * kH / 2);
  }
}

TEST(Median, DepthEqualsBruteForceSort) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> depth(0.5f, 4.0f);
  std::bernoulli_distribution hole(0.3);
  DepthImage d(37, 23);
  for (std::size_t i = 0; i < d.size(); ++i) d[i] = hole(rng) ? 0.0f : depth(rng);
  for (int size : {3, 5}) {
    const DepthImage f = medianFilterDepth(d, size);
    const int r = size / 2;
    for (int v = 0; v < d.height(); ++v)
      for (int u = 0; u < d.width(); ++u) {
        if (!validDepth(d(u, v))) {
          EXPECT_EQ(f(u, v), 0.0f);
          continue;
        }
        std::vector<float> values;
        for (int y = v - r; y <= v + r; ++y)
          for (int x = u - r; x <= u + r; ++x)
            if (d.inside(x, y) && validDepth(d(x, y))) values.push_back(d(x, y));
        std::sort(values.begin(), values.end());
        ASSERT_EQ(f(u, v), values[(values.size() - 1) / 2]) << "size " << size << " at " << u << "," << v;
      }
  }
}

TEST(Median, ColourEqualsBruteForceSortPerChannel) {
  std::mt19937 rng(12);
  std::uniform_int_distribution<int> level(0, 255);
  ColourImage c(29, 17);
  for (std::size_t i = 0; i < c.size(); ++i)
    c[i] = {std::uint8_t(level(rng)), std::uint8_t(level(rng)), std::uint8_t(level(rng))};
  for (int size : {3, 5}) {
    const ColourImage f = medianFilterColour(c, size);
    const int r = size / 2;
    for (int v = 0; v < c.height(); ++v)
      for (int u = 0; u < c.width(); ++u) {
        std::vector<int> ch[3];
        for (int y = v - r; y <= v + r; ++y)
          for (int x = u - r; x <= u + r; ++x)
            if (c.inside(x, y)) ch[0].push_back(c(x, y).r), ch[1].push_back(c(x, y).g), ch[2].push_back(c(x, y).b);
        for (auto& values : ch) std::sort(values.begin(), values.end());
        const std::size_t m = (ch[0].size() - 1) / 2;
        ASSERT_EQ(f(u, v), (Rgb8{std::uint8_t(ch[0][m]), std::uint8_t(ch[1][m]), std::uint8_t(ch[2][m])}))
            << "size " << size << " at " << u << "," << v;
      }
  }
}

namespace {

/// He et al. 2010 Algorithm 1 written out directly: every window mean an explicit O(r^2) loop, over the
/// valid pixels of clipped windows, models averaged over the windows that hold a valid pixel.
GreyImage naiveGuided(const GreyImage& p, const GreyImage& guide, const GreyImage* valid, int r, double eps) {
  const int w = p.width(), h = p.height();
  auto ok = [&](int u, int v) { return valid == nullptr || (*valid)(u, v) > 0.0f; };
  std::vector<double> a(p.size(), 0), b(p.size(), 0);
  std::vector<bool> has(p.size(), false);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      double n = 0, si = 0, sp = 0;
      for (int y = v - r; y <= v + r; ++y)
        for (int x = u - r; x <= u + r; ++x)
          if (p.inside(x, y) && ok(x, y)) n += 1, si += guide(x, y), sp += p(x, y);
      if (n == 0) continue;
      const double mi = si / n, mp = sp / n;
      double var = 0, cov = 0;  // two-pass: no cancellation in the reference
      for (int y = v - r; y <= v + r; ++y)
        for (int x = u - r; x <= u + r; ++x)
          if (p.inside(x, y) && ok(x, y)) var += (guide(x, y) - mi) * (guide(x, y) - mi), cov += (guide(x, y) - mi) * (p(x, y) - mp);
      const double ak = (cov / n) / (var / n + eps);
      const std::size_t k = std::size_t(v) * w + u;
      a[k] = ak, b[k] = mp - ak * mi, has[k] = true;
    }
  GreyImage q(w, h, 0.0f);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      if (!ok(u, v)) continue;
      double n = 0, sa = 0, sb = 0;
      for (int y = v - r; y <= v + r; ++y)
        for (int x = u - r; x <= u + r; ++x) {
          if (!p.inside(x, y)) continue;
          const std::size_t k = std::size_t(y) * w + x;
          if (has[k]) n += 1, sa += a[k], sb += b[k];
        }
      q(u, v) = float((sa * guide(u, v) + sb) / n);
    }
  return q;
}

}  // namespace

TEST(Guided, MatchesTheNaiveReference) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> value(0.0f, 1.0f);
  std::bernoulli_distribution hole(0.2);
  GreyImage input(41, 77), guide(41, 77), mask(41, 77);  // taller than one band of rows (32)
  for (std::size_t i = 0; i < input.size(); ++i) {
    guide[i] = value(rng);
    input[i] = 1.0f + 0.5f * guide[i] + 0.2f * value(rng);  // correlated with the guide, plus noise
    mask[i] = hole(rng) ? 0.0f : 1.0f;
  }
  for (const bool masked : {false, true})
    for (const int r : {1, 2, 4})
      for (const float eps : {1e-3f, 1e-1f}) {
        SCOPED_TRACE(testing::Message() << "masked " << masked << " r " << r << " eps " << eps);
        const GreyImage* valid = masked ? &mask : nullptr;
        const GreyImage fast = guidedFilter(input, guide, valid, r, eps);
        const GreyImage ref = naiveGuided(input, guide, valid, r, eps);
        double worst = 0;
        for (std::size_t i = 0; i < ref.size(); ++i) worst = std::max(worst, double(std::abs(fast[i] - ref[i])));
        EXPECT_LT(worst, 2e-5);
        if (masked)
          for (std::size_t i = 0; i < ref.size(); ++i)
            if (mask[i] == 0.0f) {
              ASSERT_EQ(fast[i], 0.0f);
            }
      }
  // The filter really filters: output differs from the input by the noise it removes.
  const GreyImage q = guidedFilter(input, guide, nullptr, 2, 1e-1f);
  double change = 0;
  for (std::size_t i = 0; i < q.size(); ++i) change = std::max(change, double(std::abs(q[i] - input[i])));
  EXPECT_GT(change, 0.05);
}

// ---- Colour ---------------------------------------------------------------------------------------------

TEST(ColourFilters, KeepAColourEdge) {
  for (const Case& c : colourCases()) {
    SCOPED_TRACE(c.label);
    const ColourImage f = filtered(stepFrame(), c.options).colour;
    int worst = 0;
    for (int v = 0; v < kH; ++v)
      for (int u = 0; u < kW; ++u) {
        const Rgb8 want = u < kW / 2 ? kLeftColour : kRightColour, got = f(u, v);
        worst = std::max({worst, std::abs(got.r - want.r), std::abs(got.g - want.g), std::abs(got.b - want.b)});
      }
    // The red step is 140 levels; a blurring filter (box 5x5) would be off by ~56 next to the edge.
    EXPECT_LE(worst, 12) << "largest channel deviation from the step";
  }
}

TEST(ColourFilters, ReduceGaussianNoiseOnAFlatColour) {
  const RgbdFrame noisy = noisyPlaneFrame(9);
  const double before = colourStd(noisy.colour);
  ASSERT_NEAR(before, 8.0, 0.5);
  for (const Case& c : colourCases()) {
    SCOPED_TRACE(c.label);
    const double after = colourStd(filtered(noisy, c.options).colour);
    const double bound = 0.5;  // measured 0.18 (guided grey) to 0.42 (guided self, eps just above the noise)
    EXPECT_LT(after / before, bound) << "std " << before << " -> " << after;
  }
}

// ---- Options --------------------------------------------------------------------------------------------

TEST(EdgePreservingOptions, BadNamesAndParametersAreClearErrors) {
  auto message = [](const EdgePreservingOptions& o) -> std::string {
    RgbdFrame frame = stepFrame();
    frame.colour = {};
    try {
      applyEdgePreservingFilters(frame, o);
    } catch (const Error& e) {
      return e.what();
    }
    return "no error";
  };
  EdgePreservingOptions o;
  o.depth = "gaussian";
  EXPECT_NE(message(o).find("unknown depth filter 'gaussian'"), std::string::npos) << message(o);
  o = {};
  o.colour = "median+";
  EXPECT_NE(message(o).find("unknown colour filter ''"), std::string::npos) << message(o);
  o = {};
  o.median_size = 4;
  EXPECT_NE(message(o).find("size 4"), std::string::npos) << message(o);
  o = {};
  o.depth = "guided";
  o.depth_guided.guide = "grey";  // but the frame has no colour
  EXPECT_NE(message(o).find("registered colour"), std::string::npos) << message(o);
  o.depth_guided.guide = "depth";
  EXPECT_NE(message(o).find("unknown guide 'depth'"), std::string::npos) << message(o);
  o = {};
  o.colour_guided.eps = 0.0f;
  EXPECT_NE(message(o).find("eps"), std::string::npos) << message(o);
  // Defaults are valid, and "none" leaves the frame untouched.
  EXPECT_NO_THROW(validate(EdgePreservingOptions{}));
  o = {};
  o.depth = o.colour = "none";
  const RgbdFrame noisy = noisyPlaneFrame(1), same = filtered(noisy, o);
  EXPECT_TRUE(std::equal(noisy.depth.data(), noisy.depth.data() + noisy.depth.size(), same.depth.data()));
  EXPECT_TRUE(std::equal(noisy.colour.data(), noisy.colour.data() + noisy.colour.size(), same.colour.data()));
}

// ---- Normalised RGB (Eq. 2) -----------------------------------------------------------------------------

TEST(NormalisedRgb, SumsToOneAndBlackIsGrey) {
  std::mt19937 rng(2);
  std::uniform_int_distribution<int> level(0, 255);
  ColourImage c(16, 8);
  for (std::size_t i = 0; i < c.size(); ++i)
    c[i] = {std::uint8_t(level(rng)), std::uint8_t(level(rng)), std::uint8_t(level(rng))};
  c(0, 0) = {0, 0, 0};
  c(1, 0) = {10, 0, 0};
  const NormalisedRgbImage n = normalisedRgbImage(c);
  ASSERT_EQ(n.width(), 16);
  for (std::size_t i = 0; i < c.size(); ++i) {
    EXPECT_NEAR(n.r[i] + n.g[i] + n.b[i], 1.0f, 1e-6f);
    const float sum = float(c[i].r) + c[i].g + c[i].b;
    if (sum > 0) {
      EXPECT_NEAR(n.g[i], c[i].g / sum, 1e-6f);
    }
  }
  EXPECT_FLOAT_EQ(n.r[0], 1.0f / 3.0f);
  EXPECT_FLOAT_EQ(n.b[0], 1.0f / 3.0f);
  EXPECT_FLOAT_EQ(n.r[1], 1.0f);
  // Intensity invariance, the point of Eq. 2: a colour and its half-bright version agree.
  EXPECT_TRUE(normalisedRgb({200, 100, 40}).isApprox(normalisedRgb({100, 50, 20})));
  EXPECT_NEAR(greyValue({255, 255, 255}), 1.0f, 1e-6f);
  EXPECT_NEAR(greyValue({0, 255, 0}), 0.587f, 1e-6f);
}
