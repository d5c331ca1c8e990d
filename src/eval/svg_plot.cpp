// Dependency-free SVG plots of an evaluation: the x-y top view of ground truth against the aligned
// estimate (equal aspect, like evaluate_ate.py --plot) and the per-pose / per-pair errors over time.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <system_error>
#include <vector>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/eval/tum_tools.h"

namespace rgbdslam {
namespace {

constexpr const char* kGtColour = "#222222";
constexpr const char* kEstColour = "#1f77b4";
constexpr const char* kDiffColour = "#d62728";
constexpr const char* kRpeColour = "#ff7f0e";
constexpr const char* kFont = "font-family=\"DejaVu Sans, Helvetica, Arial, sans-serif\"";

std::string escapeXml(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

struct Range {
  double lo = 0.0, hi = 1.0;
  double span() const { return hi - lo; }
};

// Widens a degenerate or non-finite range so that it can be drawn.
Range usableRange(double lo, double hi) {
  if (!std::isfinite(lo) || !std::isfinite(hi) || lo > hi) return {0.0, 1.0};
  if (hi - lo < 1e-12) {
    const double pad = std::max(0.5 * std::abs(lo), 1e-3);
    return {lo - pad, hi + pad};
  }
  return {lo, hi};
}

// Tick spacing of 1, 2 or 5 times a power of ten giving about target ticks over the span.
double niceStep(double span, int target) {
  const double raw = span / std::max(1, target);
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  const double fraction = raw / magnitude;
  const double nice = fraction < 1.5 ? 1.0 : fraction < 3.0 ? 2.0 : fraction < 7.0 ? 5.0 : 10.0;
  return nice * magnitude;
}

std::vector<double> ticksIn(const Range& r, double step) {
  std::vector<double> ticks;
  const double first = std::ceil(r.lo / step - 1e-9) * step;
  for (double t = first; t <= r.hi + 1e-9 * step; t += step) ticks.push_back(std::abs(t) < 1e-12 * step ? 0.0 : t);
  return ticks;
}

std::string tickLabel(double value, double step) {
  const int decimals = std::max(0, static_cast<int>(-std::floor(std::log10(step) + 1e-9)));
  return fmt::format("{:.{}f}", value, decimals);
}

// A rectangular plotting area mapping data coordinates to SVG pixels (y up).
struct Axes {
  double left, top, width, height;
  Range x, y;
  double px(double v) const { return left + (v - x.lo) / x.span() * width; }
  double py(double v) const { return top + height - (v - y.lo) / y.span() * height; }
};

void drawAxes(std::string& svg, const Axes& ax, double x_step, double y_step, const std::string& x_label,
              const std::string& y_label) {
  svg += fmt::format(
      "<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\" fill=\"#ffffff\" stroke=\"none\"/>\n",
      ax.left, ax.top, ax.width, ax.height);
  svg += "<g stroke=\"#e3e3e3\" stroke-width=\"1\">\n";
  for (double t : ticksIn(ax.x, x_step))
    svg += fmt::format("<line x1=\"{0:.2f}\" y1=\"{1:.2f}\" x2=\"{0:.2f}\" y2=\"{2:.2f}\"/>\n", ax.px(t), ax.top,
                       ax.top + ax.height);
  for (double t : ticksIn(ax.y, y_step))
    svg += fmt::format("<line x1=\"{1:.2f}\" y1=\"{0:.2f}\" x2=\"{2:.2f}\" y2=\"{0:.2f}\"/>\n", ax.py(t), ax.left,
                       ax.left + ax.width);
  svg += "</g>\n";
  svg += fmt::format(
      "<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\" fill=\"none\" stroke=\"#444444\" "
      "stroke-width=\"1\"/>\n",
      ax.left, ax.top, ax.width, ax.height);
  svg += fmt::format("<g {} font-size=\"12\" fill=\"#333333\">\n", kFont);
  for (double t : ticksIn(ax.x, x_step)) {
    const double x = ax.px(t), y = ax.top + ax.height;
    svg += fmt::format("<line x1=\"{0:.2f}\" y1=\"{1:.2f}\" x2=\"{0:.2f}\" y2=\"{2:.2f}\" stroke=\"#444444\"/>\n", x, y,
                       y + 5);
    svg += fmt::format("<text x=\"{:.2f}\" y=\"{:.2f}\" text-anchor=\"middle\">{}</text>\n", x, y + 19,
                       tickLabel(t, x_step));
  }
  for (double t : ticksIn(ax.y, y_step)) {
    const double y = ax.py(t);
    svg += fmt::format("<line x1=\"{0:.2f}\" y1=\"{1:.2f}\" x2=\"{2:.2f}\" y2=\"{1:.2f}\" stroke=\"#444444\"/>\n",
                       ax.left - 5, y, ax.left);
    svg += fmt::format("<text x=\"{:.2f}\" y=\"{:.2f}\" text-anchor=\"end\">{}</text>\n", ax.left - 8, y + 4,
                       tickLabel(t, y_step));
  }
  svg += fmt::format("<text x=\"{:.2f}\" y=\"{:.2f}\" text-anchor=\"middle\" font-size=\"13\">{}</text>\n",
                     ax.left + ax.width / 2, ax.top + ax.height + 40, escapeXml(x_label));
  const double label_x = ax.left - 58, label_y = ax.top + ax.height / 2;
  svg += fmt::format(
      "<text x=\"{0:.2f}\" y=\"{1:.2f}\" text-anchor=\"middle\" font-size=\"13\" "
      "transform=\"rotate(-90 {0:.2f} {1:.2f})\">{2}</text>\n",
      label_x, label_y, escapeXml(y_label));
  svg += "</g>\n";
}

// Polyline(s) through the points, broken where consecutive samples are more than max_gap apart in time.
void drawSeries(std::string& svg, const Axes& ax, const std::vector<double>& times, const std::vector<double>& xs,
                const std::vector<double>& ys, double max_gap, const char* colour, double width) {
  // Sparse series (keyframes) get a dot per sample; otherwise only isolated samples do, which a
  // one-point polyline would leave invisible.
  const bool dots = xs.size() <= 200;
  std::string points, markers;
  std::size_t run = 0;
  const auto flush = [&] {
    if (run > 1)
      svg += fmt::format(
          "<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"{}\" stroke-linejoin=\"round\" "
          "stroke-linecap=\"round\" points=\"{}\"/>\n",
          colour, width, points);
    points.clear();
    run = 0;
  };
  for (std::size_t i = 0; i < xs.size(); ++i) {
    if (i > 0 && times[i] - times[i - 1] > max_gap) flush();
    const double x = ax.px(xs[i]), y = ax.py(ys[i]);
    points += fmt::format("{:.2f},{:.2f} ", x, y);
    ++run;
    const bool isolated = (i == 0 || times[i] - times[i - 1] > max_gap) &&
                          (i + 1 == xs.size() || times[i + 1] - times[i] > max_gap);
    if (dots || isolated) markers += fmt::format("<circle cx=\"{:.2f}\" cy=\"{:.2f}\" r=\"{}\"/>\n", x, y, width + 0.8);
  }
  flush();
  if (!markers.empty()) svg += fmt::format("<g fill=\"{}\" stroke=\"none\">\n{}</g>\n", colour, markers);
}

// Twice the median sampling interval: the gap rule of the TUM scripts' plot_traj.
double gapThreshold(const std::vector<double>& times) {
  std::vector<double> intervals;
  for (std::size_t i = 1; i < times.size(); ++i) intervals.push_back(times[i] - times[i - 1]);
  const double m = tum::median(intervals);
  return std::isfinite(m) && m > 0 ? 2.0 * m : std::numeric_limits<double>::infinity();
}

struct LegendEntry {
  std::string label;
  const char* colour;
  bool dashed = false;
};

void drawLegend(std::string& svg, double right, double top, const std::vector<LegendEntry>& entries) {
  std::size_t longest = 0;
  for (const auto& e : entries) longest = std::max(longest, e.label.size());
  const double width = 44.0 + 7.0 * static_cast<double>(longest), height = 8.0 + 18.0 * entries.size();
  const double left = right - width - 8;
  svg += fmt::format(
      "<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\" fill=\"#ffffff\" fill-opacity=\"0.9\" "
      "stroke=\"#bbbbbb\" rx=\"3\"/>\n",
      left, top + 8, width, height);
  for (std::size_t k = 0; k < entries.size(); ++k) {
    const double y = top + 8 + 14 + 18.0 * k;
    svg += fmt::format("<line x1=\"{:.1f}\" y1=\"{:.1f}\" x2=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"{}\" stroke-width=\"2.5\"{}/>\n",
                       left + 8, y - 4, left + 32, y - 4, entries[k].colour,
                       entries[k].dashed ? " stroke-dasharray=\"5,3\"" : "");
    svg += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\" {} font-size=\"12\" fill=\"#222222\">{}</text>\n", left + 38,
                       y, kFont, escapeXml(entries[k].label));
  }
}

std::string svgHeader(double width, double height) {
  return fmt::format(
      "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{0:.0f}\" height=\"{1:.0f}\" viewBox=\"0 0 {0:.0f} {1:.0f}\">\n"
      "<rect width=\"100%\" height=\"100%\" fill=\"#fafafa\"/>\n",
      width, height);
}

void drawTitle(std::string& svg, double x, double y, const std::string& title, const std::string& subtitle) {
  svg += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\" {} font-size=\"16\" font-weight=\"bold\" fill=\"#111111\">{}</text>\n",
                     x, y, kFont, escapeXml(title));
  if (!subtitle.empty())
    svg += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\" {} font-size=\"12\" fill=\"#555555\">{}</text>\n", x, y + 18,
                       kFont, escapeXml(subtitle));
}

void drawNoData(std::string& svg, const Axes& ax) {
  svg += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\" {} font-size=\"14\" fill=\"#888888\" text-anchor=\"middle\">no data</text>\n",
                     ax.left + ax.width / 2, ax.top + ax.height / 2, kFont);
}

}  // namespace

void writeTrajectoryPlotSvg(const std::string& path, const AteResult& ate) {
  const double canvas_w = 720, canvas_h = 720;
  Axes ax{80, 70, canvas_w - 80 - 30, canvas_h - 70 - 70, {}, {}};

  const std::size_t n = std::min(ate.gt_positions.size(), ate.est_aligned_positions.size());
  double x_lo = std::numeric_limits<double>::infinity(), x_hi = -x_lo, y_lo = x_lo, y_hi = -x_lo;
  std::vector<double> gx, gy, ex, ey;
  for (std::size_t i = 0; i < n; ++i) {
    gx.push_back(ate.gt_positions[i].x());
    gy.push_back(ate.gt_positions[i].y());
    ex.push_back(ate.est_aligned_positions[i].x());
    ey.push_back(ate.est_aligned_positions[i].y());
    for (const Eigen::Vector3d* p : {&ate.gt_positions[i], &ate.est_aligned_positions[i]}) {
      x_lo = std::min(x_lo, p->x());
      x_hi = std::max(x_hi, p->x());
      y_lo = std::min(y_lo, p->y());
      y_hi = std::max(y_hi, p->y());
    }
  }
  // Equal aspect: one metre is the same number of pixels on both axes; the smaller span is centred.
  Range xr = usableRange(x_lo, x_hi), yr = usableRange(y_lo, y_hi);
  const double pad = 0.06 * std::max(xr.span(), yr.span());
  xr = {xr.lo - pad, xr.hi + pad};
  yr = {yr.lo - pad, yr.hi + pad};
  const double metres_per_px = std::max(xr.span() / ax.width, yr.span() / ax.height);
  const double xc = 0.5 * (xr.lo + xr.hi), yc = 0.5 * (yr.lo + yr.hi);
  ax.x = {xc - 0.5 * metres_per_px * ax.width, xc + 0.5 * metres_per_px * ax.width};
  ax.y = {yc - 0.5 * metres_per_px * ax.height, yc + 0.5 * metres_per_px * ax.height};
  const double step = niceStep(std::max(ax.x.span(), ax.y.span()), 8);  // same spacing on both axes

  std::string svg = svgHeader(canvas_w, canvas_h);
  drawTitle(svg, ax.left, 28, "Trajectory, top view (x-y)",
            fmt::format("ATE rmse {:.4f} m over {} pairs; estimate rigidly aligned to ground truth (Horn)",
                        ate.error.rmse, ate.pairs));
  drawAxes(svg, ax, step, step, "x [m]", "y [m]");
  svg += fmt::format("<clipPath id=\"plot-area\"><rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\"/></clipPath>\n",
                     ax.left, ax.top, ax.width, ax.height);
  svg += "<g clip-path=\"url(#plot-area)\">\n";
  if (n == 0) {
    drawNoData(svg, ax);
  } else {
    // Differences between associated positions, thinned to at most ~400 segments to keep the file light.
    const std::size_t stride = std::max<std::size_t>(1, n / 400);
    svg += fmt::format("<g stroke=\"{}\" stroke-width=\"0.8\" stroke-opacity=\"0.6\">\n", kDiffColour);
    for (std::size_t i = 0; i < n; i += stride)
      svg += fmt::format("<line x1=\"{:.2f}\" y1=\"{:.2f}\" x2=\"{:.2f}\" y2=\"{:.2f}\"/>\n", ax.px(gx[i]),
                         ax.py(gy[i]), ax.px(ex[i]), ax.py(ey[i]));
    svg += "</g>\n";
    std::vector<double> times = ate.stamps;
    if (times.size() != n) {
      times.resize(n);
      for (std::size_t i = 0; i < n; ++i) times[i] = static_cast<double>(i);
    }
    const double gap = gapThreshold(times);
    drawSeries(svg, ax, times, gx, gy, gap, kGtColour, 1.8);
    drawSeries(svg, ax, times, ex, ey, gap, kEstColour, 1.5);
    svg += fmt::format("<circle cx=\"{:.2f}\" cy=\"{:.2f}\" r=\"4\" fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\"/>\n",
                       ax.px(gx.front()), ax.py(gy.front()), kGtColour);
  }
  svg += "</g>\n";
  drawLegend(svg, ax.left + ax.width, ax.top,
             {{"ground truth", kGtColour}, {"estimate (aligned)", kEstColour}, {"difference", kDiffColour}});
  svg += "</svg>\n";
  writeFileAtomic(path, svg);
}

void writeErrorPlotSvg(const std::string& path, const AteResult& ate, const RpeResult& rpe) {
  const double canvas_w = 860, canvas_h = 640;
  const double left = 80, right = 30, panel_h = 210;
  double t0 = std::numeric_limits<double>::infinity(), t1 = -t0;
  for (const auto* stamps : {&ate.stamps, &rpe.stamps})
    if (!stamps->empty()) {
      t0 = std::min(t0, stamps->front());
      t1 = std::max(t1, stamps->back());
    }
  if (!std::isfinite(t0)) t0 = t1 = 0.0;
  Range time_range = usableRange(0.0, t1 - t0);
  time_range = {time_range.lo - 0.015 * time_range.span(), time_range.hi + 0.015 * time_range.span()};  // room for dots
  const double time_step = niceStep(time_range.span(), 10);

  std::string svg = svgHeader(canvas_w, canvas_h);
  drawTitle(svg, left, 28, "Errors over time",
            fmt::format("ATE rmse {:.4f} m ({} poses); RPE trans rmse {:.4f} m, rot rmse {:.3f} deg ({} pairs)",
                        ate.error.rmse, ate.pairs, rpe.trans.rmse, rpe.rot_deg.rmse, rpe.pairs));

  const auto panel = [&](double top, const std::vector<double>& stamps, const std::vector<double>& errors,
                         double rmse, const char* colour, const std::string& y_label, const std::string& name,
                         int clip_id) {
    const std::size_t n = std::min(stamps.size(), errors.size());
    double hi = 0.0;
    for (std::size_t i = 0; i < n; ++i)
      if (std::isfinite(errors[i])) hi = std::max(hi, errors[i]);
    Range y_range = usableRange(0.0, hi * 1.08);
    y_range.lo -= 0.02 * y_range.span();
    Axes ax{left, top, canvas_w - left - right, panel_h, time_range, y_range};
    const double y_step = niceStep(ax.y.span(), 5);
    drawAxes(svg, ax, time_step, y_step, fmt::format("time [s] since {:.3f}", t0), y_label);
    svg += fmt::format("<clipPath id=\"panel-{}\"><rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\"/></clipPath>\n",
                       clip_id, ax.left, ax.top, ax.width, ax.height);
    svg += fmt::format("<g clip-path=\"url(#panel-{})\">\n", clip_id);
    if (n == 0) {
      drawNoData(svg, ax);
    } else {
      std::vector<double> times(stamps.begin(), stamps.begin() + static_cast<std::ptrdiff_t>(n)), xs(n);
      for (std::size_t i = 0; i < n; ++i) xs[i] = times[i] - t0;
      const std::vector<double> ys(errors.begin(), errors.begin() + static_cast<std::ptrdiff_t>(n));
      drawSeries(svg, ax, times, xs, ys, gapThreshold(times), colour, 1.3);
      svg += fmt::format(
          "<line x1=\"{:.2f}\" y1=\"{:.2f}\" x2=\"{:.2f}\" y2=\"{:.2f}\" stroke=\"{}\" stroke-width=\"1.5\" "
          "stroke-dasharray=\"5,3\"/>\n",
          ax.left, ax.py(rmse), ax.left + ax.width, ax.py(rmse), kDiffColour);
    }
    svg += "</g>\n";
    drawLegend(svg, ax.left + ax.width, ax.top,
               {{name, colour}, {fmt::format("rmse {:.4f} m", rmse), kDiffColour, true}});
  };
  panel(70, ate.stamps, ate.errors, ate.error.rmse, kEstColour, "ATE [m]", "ATE per pose", 0);
  panel(70 + panel_h + 80, rpe.stamps, rpe.trans_errors, rpe.trans.rmse, kRpeColour, "RPE trans. [m]",
        "RPE translational per pair", 1);
  svg += "</svg>\n";
  writeFileAtomic(path, svg);
}

}  // namespace rgbdslam
