// `rgbdslam bench grid`: the hypothesis-grid odometry of seed 001 on real data.
//  - speed: microseconds per hypothesis, contour samples per frame and distance-map time (medians over pairs);
//  - --pairs-report: per consecutive pair, rotation / translation errors against ground truth of plain
//    projective ICP, the grid alone and grid + ICP, all started from the identity (the previous pose);
//  - --precision: Sect. 4.1's protocol, each of N frames registered against itself from random initial
//    offsets (translation 0-0.5 m, then rotation 0-15 deg), residuals and success rate.
#include <spdlog/spdlog.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <ctime>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>

#include "commands.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/eval/tum_tools.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/odometry/grid_tracker.h"
#include "rgbdslam/odometry/tracker.h"

namespace rgbdslam::app {
namespace {

constexpr int kUnsetInt = std::numeric_limits<int>::min();
constexpr double kUnsetDouble = -std::numeric_limits<double>::max();

struct BenchGridFlags {
  std::string dataset, json, pairs_report, precision;
  int pairs = 0, precision_frames = 30, gap = 1;
  // kUnset*: not given, GridOptions' default. Any given value is used (and validate() refuses a bad one),
  // so that `--translation-steps 0` is an error instead of being silently ignored.
  double translation_range = kUnsetDouble, rotation_range_deg = kUnsetDouble;
  int translation_steps = kUnsetInt, rotation_steps = kUnsetInt, refinements = kUnsetInt;
  unsigned seed = 1;
  bool bresenham = false;
};

double median(std::vector<double> v) { return v.empty() ? 0.0 : tum::median(std::move(v)); }

double threadCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

double cpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

struct Loader {
  const TumDataset& dataset;
  std::unique_ptr<UndistortMap> map;
  PinholeCamera camera;
  RgbdFrame load(std::size_t i) const {
    RgbdFrame f = dataset.load(i);
    if (map) f.depth = undistortDepth(f.depth, *map);
    return f;
  }
};

GridOptions gridOptions(const BenchGridFlags& f) {
  GridOptions g;
  for (int a = 0; a < 3; ++a) {
    if (f.translation_range != kUnsetDouble) g.translation_range[a] = f.translation_range;
    if (f.rotation_range_deg != kUnsetDouble) g.rotation_range_deg[a] = f.rotation_range_deg;
    if (f.translation_steps != kUnsetInt) g.translation_steps[a] = f.translation_steps;
    if (f.rotation_steps != kUnsetInt) g.rotation_steps[a] = f.rotation_steps;
  }
  if (f.refinements != kUnsetInt) g.refinements = f.refinements;
  for (double v : {g.translation_range[0], g.rotation_range_deg[0]})
    if (!std::isfinite(v)) fail("bench grid: --translation-range and --rotation-range-deg must be finite (got {})", v);
  g.bresenham = f.bresenham;
  validate(g);
  std::int64_t hypotheses = 1;
  for (int a = 0; a < 3; ++a) hypotheses *= std::int64_t(g.translation_steps[a]) * g.rotation_steps[a];
  if (hypotheses > 10'000'000)
    fail("bench grid: {} hypotheses per round (--translation-steps^3 x --rotation-steps^3) is more than 10^7", hypotheses);
  return g;
}

double rotationErrorDeg(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B) {
  return so3::angle(A.linear().transpose() * B.linear()) * 180.0 / M_PI;
}
double translationError(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B) {
  return (A.translation() - B.translation()).norm();
}

/// Registrations below these errors count as successes in the reports.
constexpr double kSuccessDeg = 2.0, kSuccessM = 0.05;

nlohmann::json pairsReport(const Loader& loader, const std::vector<GridFrame>& frames, const GridOptions& grid,
                           const TrackerConfig& tracker, std::size_t gap, std::string& markdown) {
  const TumDataset& ds = loader.dataset;
  if (!ds.groundTruth()) fail("bench grid --pairs-report: {} has no groundtruth.txt", ds.folder());
  nlohmann::json rows = nlohmann::json::array();
  markdown =
      "| pair | GT rot (deg) | GT trans (m) | icp rot | icp trans | grid rot | grid trans | grid+icp rot | grid+icp "
      "trans |\n|---|---|---|---|---|---|---|---|---|\n";
  int ok_icp = 0, ok_grid = 0, ok_gi = 0, n = 0;
  for (std::size_t ref = 0; ref + gap < frames.size(); ++ref) {
    Eigen::Isometry3d T_w_ref, T_w_cur;
    if (!interpolatePose(*ds.groundTruth(), ds.entry(ref).rgb_timestamp, T_w_ref) ||
        !interpolatePose(*ds.groundTruth(), ds.entry(ref + gap).rgb_timestamp, T_w_cur))
      continue;
    const Eigen::Isometry3d gt = T_w_ref.inverse() * T_w_cur;
    const Eigen::Isometry3d I = Eigen::Isometry3d::Identity();
    const IcpResult icp = alignProjectivePointToPlane(frames[ref + gap].pyramid, frames[ref].pyramid, I, tracker.icp);
    const GridRegistration gi = registerGrid(frames[ref + gap], frames[ref], I, grid, &tracker.icp);
    const GridSearchResult& g = gi.grid;  // the grid stage alone
    const double e[6] = {rotationErrorDeg(icp.T_target_source, gt), translationError(icp.T_target_source, gt),
                         rotationErrorDeg(g.T_ref_cur, gt),           translationError(g.T_ref_cur, gt),
                         rotationErrorDeg(gi.T_ref_cur, gt),          translationError(gi.T_ref_cur, gt)};
    auto ok = [&](int k) { return e[2 * k] < kSuccessDeg && e[2 * k + 1] < kSuccessM; };
    // An invalid result is a failure whatever its pose happens to be (it is the start pose or a guess).
    ok_icp += ok(0) && icp.valid, ok_grid += ok(1) && g.valid, ok_gi += ok(2) && gi.valid, ++n;
    const double gt_rot = so3::angle(gt.linear()) * 180 / M_PI, gt_trans = gt.translation().norm();
    markdown += fmt::format("| {}-{} | {:.1f} | {:.3f} | {:.2f}{} | {:.3f} | {:.2f}{} | {:.3f} | {:.2f}{} | {:.3f} |\n", ref,
                            ref + gap, gt_rot, gt_trans, e[0], icp.valid ? "" : " (invalid)", e[1], e[2],
                            g.valid ? "" : " (invalid)", e[3], e[4], gi.valid ? "" : " (invalid)", e[5]);
    const std::size_t i = ref + gap;
    rows.push_back({{"pair", {ref, i}},
                    {"gt_rotation_deg", gt_rot},
                    {"gt_translation_m", gt_trans},
                    {"icp", {{"rotation_error_deg", e[0]}, {"translation_error_m", e[1]}, {"valid", icp.valid}}},
                    {"grid", {{"rotation_error_deg", e[2]}, {"translation_error_m", e[3]}, {"likelihood", g.likelihood}, {"valid", g.valid}}},
                    {"grid_icp",
                     {{"rotation_error_deg", e[4]}, {"translation_error_m", e[5]}, {"refined", gi.refined}, {"likelihood", gi.likelihood}, {"valid", gi.valid}}}});
  }
  markdown += fmt::format(
      "\nPairs within {} deg and {} m: icp-p2l-projective {}/{}, grid {}/{}, grid+icp {}/{} (all from the identity).\n",
      kSuccessDeg, kSuccessM, ok_icp, n, ok_grid, n, ok_gi, n);
  return {{"pairs", rows}, {"success", {{"icp", ok_icp}, {"grid", ok_grid}, {"grid_icp", ok_gi}, {"of", n}}}};
}

nlohmann::json precisionReport(const Loader& loader, const BenchGridFlags& f, const TrackerConfig& tracker,
                               std::string& markdown) {
  const std::size_t count = std::min<std::size_t>(std::max(1, f.precision_frames), loader.dataset.size());
  std::mt19937 rng(f.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> gauss;
  auto randomAxis = [&] {
    Eigen::Vector3d a(gauss(rng), gauss(rng), gauss(rng));
    return Eigen::Vector3d(a.normalized());
  };
  // Grids wide enough for the offsets (Sect. 4.2's largest: +-0.5 m, +-15 deg), the other half fixed nearly.
  GridOptions translation_grid = gridOptions(f), rotation_grid = gridOptions(f);
  for (int a = 0; a < 3; ++a) {
    translation_grid.translation_range[a] = 0.5, translation_grid.translation_steps[a] = 11;
    translation_grid.rotation_range_deg[a] = 1.0, translation_grid.rotation_steps[a] = 3;
    rotation_grid.rotation_range_deg[a] = 15.0, rotation_grid.rotation_steps[a] = 11;
    rotation_grid.translation_range[a] = 0.02, rotation_grid.translation_steps[a] = 3;
  }
  nlohmann::json trials = nlohmann::json::array();
  struct Stats {
    std::vector<double> grid_t, grid_r, gi_t, gi_r;
    int success = 0, n = 0;
  } stats[2];
  for (std::size_t k = 0; k < count; ++k) {
    const std::size_t index = count == 1 ? 0 : k * (loader.dataset.size() - 1) / (count - 1);
    const GridFrame frame = prepareGridFrame(loader.load(index).depth, loader.camera, tracker.pyramid, translation_grid);
    for (int kind = 0; kind < 2; ++kind) {
      Eigen::Isometry3d offset = Eigen::Isometry3d::Identity();
      double magnitude;
      if (kind == 0) {
        magnitude = 0.5 * unit(rng);
        offset.translation() = magnitude * randomAxis();
      } else {
        magnitude = 15.0 * unit(rng);
        offset.linear() = so3::exp(magnitude * M_PI / 180.0 * randomAxis());
      }
      const GridOptions& grid = kind == 0 ? translation_grid : rotation_grid;
      const GridRegistration gi = registerGrid(frame, frame, offset, grid, &tracker.icp);
      const GridSearchResult& g = gi.grid;  // the grid stage alone
      const Eigen::Isometry3d I = Eigen::Isometry3d::Identity();
      Stats& s = stats[kind];
      s.grid_t.push_back(translationError(g.T_ref_cur, I)), s.grid_r.push_back(rotationErrorDeg(g.T_ref_cur, I));
      s.gi_t.push_back(translationError(gi.T_ref_cur, I)), s.gi_r.push_back(rotationErrorDeg(gi.T_ref_cur, I));
      const bool success = gi.valid && s.gi_t.back() < 0.01 && s.gi_r.back() < 0.5;
      s.success += success, ++s.n;
      trials.push_back({{"frame", index},
                        {"offset", kind == 0 ? "translation" : "rotation"},
                        {"magnitude", magnitude},
                        {"grid_translation_residual_m", s.grid_t.back()},
                        {"grid_rotation_residual_deg", s.grid_r.back()},
                        {"grid_icp_translation_residual_m", s.gi_t.back()},
                        {"grid_icp_rotation_residual_deg", s.gi_r.back()},
                        {"success", success},
                        {"grid_ms", g.ms},
                        {"hypotheses", g.hypotheses}});
      spdlog::info("precision frame {} {} offset {:.3f}: grid {:.4f} m {:.3f} deg, grid+icp {:.5f} m {:.4f} deg", index,
                   kind == 0 ? "translation" : "rotation", magnitude, s.grid_t.back(), s.grid_r.back(), s.gi_t.back(),
                   s.gi_r.back());
    }
  }
  auto maxOf = [](const std::vector<double>& v) { return v.empty() ? 0.0 : *std::max_element(v.begin(), v.end()); };
  markdown = "| offsets | trials | grid residual: median / max translation (m) | median / max rotation (deg) | "
             "grid+icp: median / max translation (m) | median / max rotation (deg) | success (< 1 cm, < 0.5 deg) |\n"
             "|---|---|---|---|---|---|---|\n";
  nlohmann::json summary;
  for (int kind = 0; kind < 2; ++kind) {
    const Stats& s = stats[kind];
    const char* name = kind == 0 ? "translation 0-0.5 m" : "rotation 0-15 deg";
    markdown += fmt::format("| {} | {} | {:.4f} / {:.4f} | {:.3f} / {:.3f} | {:.5f} / {:.5f} | {:.4f} / {:.4f} | {}/{} |\n",
                            name, s.n, median(s.grid_t), maxOf(s.grid_t), median(s.grid_r), maxOf(s.grid_r),
                            median(s.gi_t), maxOf(s.gi_t), median(s.gi_r), maxOf(s.gi_r), s.success, s.n);
    summary[kind == 0 ? "translation" : "rotation"] = {{"trials", s.n}, {"success", s.success},
                                                       {"grid_translation_median_m", median(s.grid_t)},
                                                       {"grid_rotation_median_deg", median(s.grid_r)},
                                                       {"grid_icp_translation_median_m", median(s.gi_t)},
                                                       {"grid_icp_rotation_median_deg", median(s.gi_r)}};
  }
  return {{"summary", summary}, {"trials", trials}};
}

void runBenchGrid(const BenchGridFlags& f) {
  if (f.pairs < 0) fail("bench grid: --pairs must be >= 0 (0 = all), got {}", f.pairs);
  if (f.gap < 1) fail("bench grid: --gap must be >= 1, got {}", f.gap);
  if (f.precision_frames < 1) fail("bench grid: --precision-frames must be >= 1, got {}", f.precision_frames);
  const GridOptions checked = gridOptions(f);  // bad grid flags fail before the dataset is read
  (void)checked;
  for (const std::string* out : {&f.json, &f.pairs_report, &f.precision})
    if (!out->empty())
      if (const std::string problem = writeProblem(*out); !problem.empty()) fail("bench grid: '{}' {}", *out, problem);
  const TumDataset dataset(f.dataset);
  if (dataset.size() < 2) fail("bench grid: {} has fewer than 2 frames", f.dataset);
  const SensorConfig& sensor = dataset.sensor();
  Loader loader{dataset,
                sensor.camera.distortion.isZero() ? nullptr : std::make_unique<UndistortMap>(makeUndistortMap(sensor.camera)),
                sensor.camera.ideal()};
  const GridOptions grid = gridOptions(f);
  const TrackerConfig tracker;
  const std::size_t pairs = f.pairs > 0 ? std::min<std::size_t>(f.pairs, dataset.size() - 1) : dataset.size() - 1;

  std::vector<GridFrame> frames;
  std::vector<double> cold_map_ms, first_scan_ms, padded, contours, map_ms, map_sequential_ms, contour_ms, samples, us_per_hypothesis, cpu_us_per_hypothesis;
  for (std::size_t i = 0; i <= pairs; ++i) {
    frames.push_back(prepareGridFrame(loader.load(i).depth, loader.camera, tracker.pyramid, grid));
    const GridFeatures& feat = frames.back().features;
    cold_map_ms.push_back(feat.distance_map_ms);
    // Warm timings: this VM charges tens of microseconds per first-touched page, which the cold build above pays
    // for every buffer (all frames stay alive here); a tracker keeps two frames and reuses freed memory. The
    // second of two rebuilds runs on recycled memory.
    {
      const PyramidLevel& level = frames.back().pyramid.levels.at(grid.level);
      GridFeatures warm = buildGridFeatures(level.depth, level.camera, grid);
      warm = GridFeatures{};
      warm = buildGridFeatures(level.depth, level.camera, grid);
      map_ms.push_back(warm.distance_map_ms);
      first_scan_ms.push_back(warm.scans_ms);
      contour_ms.push_back(warm.contours_ms);
    }
    samples.push_back(feat.samples);
    padded.push_back(double(feat.x.size()));
    contours.push_back(double(feat.contour_length.size()));
    DistanceMapOptions sequential = grid.distance_map;
    sequential.parallel = false;
    // The baseline in the same run: the plain two scans on this thread, timed by its CPU clock, which other
    // processes' load does not inflate the way it inflates wall time.
    const double c0 = threadCpuMs();
    const DistanceMap m = computeDistanceMap(feat.contours.edges, sequential);
    map_sequential_ms.push_back(threadCpuMs() - c0);
    if (m.distance != feat.map.distance) fail("bench grid: tiled and sequential distance maps differ");
  }
  std::vector<double> scan_ms;  // the tiled scans alone, warm
  for (const GridFrame& fr : frames) {
    Timer t;
    const DistanceMap m = computeDistanceMap(fr.features.contours.edges, grid.distance_map);
    scan_ms.push_back(t.elapsedMs());
  }
  std::int64_t hypotheses = 0;
  // The baseline in the same process: every hypothesis scored whole (tracker.grid.prune false), which must find
  // the same winner.
  GridOptions whole_grid = grid;
  whole_grid.prune = false;
  std::vector<double> pruned_share, whole_us_per_hypothesis;
  for (std::size_t i = 1; i <= pairs; ++i) {
    const double c0 = cpuMs();
    const GridSearchResult r = searchHypothesisGrid(frames[i].features, frames[i - 1].features,
                                                    Eigen::Isometry3d::Identity(), grid);
    const double cpu = cpuMs() - c0;
    if (!r.valid) {
      spdlog::warn("pair {}-{}: {}", i - 1, i, r.failure);
      continue;
    }
    hypotheses = r.hypotheses;
    us_per_hypothesis.push_back(1e3 * r.ms / double(r.hypotheses));
    cpu_us_per_hypothesis.push_back(1e3 * cpu / double(r.hypotheses));
    pruned_share.push_back(double(r.pruned) / double(r.hypotheses));
    if (grid.prune) {
      const GridSearchResult w = searchHypothesisGrid(frames[i].features, frames[i - 1].features,
                                                      Eigen::Isometry3d::Identity(), whole_grid);
      if (!(w.T_ref_cur.matrix() == r.T_ref_cur.matrix()))
        fail("bench grid: pair {}-{}: the pruned search found another hypothesis than the whole one", i - 1, i);
      whole_us_per_hypothesis.push_back(1e3 * w.ms / double(w.hypotheses));
    }
  }
  // The machine is shared: also the CPU time of the search on one thread, immune to other processes' load;
  // on two otherwise idle cores the wall time per hypothesis would be about half of it.
  std::vector<double> single_us;
  {
    tbb::global_control one_thread(tbb::global_control::max_allowed_parallelism, 1);
    for (std::size_t i = 1; i <= std::min<std::size_t>(pairs, 3); ++i) {
      const double c0 = cpuMs();
      const GridSearchResult r = searchHypothesisGrid(frames[i].features, frames[i - 1].features,
                                                      Eigen::Isometry3d::Identity(), grid);
      if (r.valid) single_us.push_back(1e3 * (cpuMs() - c0) / double(r.hypotheses));
    }
  }
  nlohmann::json j = {{"dataset", f.dataset},
                      {"pairs", pairs},
                      {"hypotheses_per_pair", hypotheses},
                      {"bresenham", grid.bresenham},
                      {"us_per_hypothesis", median(us_per_hypothesis)},
                      {"cpu_us_per_hypothesis", median(cpu_us_per_hypothesis)},
                      {"pruned_share", median(pruned_share)},
                      {"unpruned_us_per_hypothesis", median(whole_us_per_hypothesis)},
                      {"single_thread_cpu_us_per_hypothesis", median(single_us)},
                      {"samples_per_frame", median(samples)},
                      {"padded_samples_per_frame", median(padded)},
                      {"contours_per_frame", median(contours)},
                      {"distance_map_ms", median(map_ms)},
                      {"distance_map_scans_ms", median(scan_ms)},
                      {"distance_map_scans_in_build_ms", median(first_scan_ms)},
                      {"distance_map_cold_ms", median(cold_map_ms)},
                      {"distance_map_sequential_scans_cpu_ms", median(map_sequential_ms)},
                      {"contours_ms", median(contour_ms)}};
  std::cout << fmt::format(
      "{} pairs, {} hypotheses each, {} samples per frame (median): {:.3f} us per hypothesis wall, {:.3f} us CPU "
      "(all threads), {:.3f} us CPU on one thread; distance map {:.2f} ms (scans {:.2f} ms tiled wall, {:.2f} ms thread CPU sequential; the rest is the "
      "nearest-point table), contours {:.2f} ms; {} contours, {} samples with SIMD padding\n",
      pairs, hypotheses, median(samples), median(us_per_hypothesis), median(cpu_us_per_hypothesis), median(single_us),
      median(map_ms),
      median(scan_ms), median(map_sequential_ms), median(contour_ms), median(contours), median(padded));
  if (!whole_us_per_hypothesis.empty())
    std::cout << fmt::format("pruning: {:.1f} % of the hypotheses stopped early; {:.3f} us per hypothesis wall against {:.3f} "
                             "scoring each whole, same winners (ratio {:.2f}, medians)\n",
                             100.0 * median(pruned_share), median(us_per_hypothesis), median(whole_us_per_hypothesis),
                             median(us_per_hypothesis) / median(whole_us_per_hypothesis));
  if (!f.pairs_report.empty()) {
    std::string md;
    j["pairs_report"] = pairsReport(loader, frames, grid, tracker, std::size_t(f.gap), md);
    writeFileAtomic(f.pairs_report, md);
    std::cout << md;
  }
  if (!f.precision.empty()) {
    std::string md;
    j["precision"] = precisionReport(loader, f, tracker, md);
    writeFileAtomic(f.precision, md);
    std::cout << md;
  }
  if (!f.json.empty()) writeFileAtomic(f.json, j.dump(2) + "\n");
}

}  // namespace

void registerBenchGridCommand(CLI::App& bench) {
  auto f = std::make_shared<BenchGridFlags>();
  CLI::App* grid = bench.add_subcommand("grid", "Hypothesis-grid odometry (seed 001): speed, pair errors, precision");
  grid->add_option("--dataset", f->dataset, "TUM-layout folder")->required();
  grid->add_option("--pairs", f->pairs, "At most this many consecutive pairs (0 = all)");
  grid->add_option("--json", f->json, "Write the figures as JSON");
  grid->add_option("--pairs-report", f->pairs_report,
                   "Markdown table of per-pair errors vs ground truth: icp-p2l-projective, grid, grid+icp");
  grid->add_option("--gap", f->gap, "--pairs-report registers frame i + gap onto frame i (1)");
  grid->add_option("--precision", f->precision, "Sect. 4.1 self-registration protocol; Markdown summary to this file");
  grid->add_option("--precision-frames", f->precision_frames, "Frames for --precision, spread over the dataset (30)");
  grid->add_option("--seed", f->seed, "Seed of the random offsets (1)");
  grid->add_option("--translation-range", f->translation_range, "Grid half-width per translation axis, m");
  grid->add_option("--rotation-range-deg", f->rotation_range_deg, "Grid half-width per rotation axis, deg");
  grid->add_option("--translation-steps", f->translation_steps, "Grid values per translation axis");
  grid->add_option("--rotation-steps", f->rotation_steps, "Grid values per rotation axis");
  grid->add_option("--refinements", f->refinements, "Coarse-to-fine rounds");
  grid->add_flag("--bresenham", f->bresenham, "Integrate Eq. 2 on Bresenham lines between samples");
  grid->callback([f] { runBenchGrid(*f); });
}

}  // namespace rgbdslam::app
