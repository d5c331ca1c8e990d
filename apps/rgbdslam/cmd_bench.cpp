// `rgbdslam bench icp`: the registration engine on consecutive real frame pairs, timed as in seed 000
// Table 1 (RBC construction, per-iteration and total ICP time) and scored by the mapping error of Sect. 5.3
// (mean distance between the landmarks mapped by this search's estimate and by an exact search's).
#include <spdlog/spdlog.h>

#include <algorithm>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <tbb/global_control.h>

#include <ctime>

#include "commands.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/eval/tum_tools.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/registration/registration.h"

namespace rgbdslam::app {
namespace {

struct BenchIcpFlags {
  std::string dataset, json, nn = "rbc-approx", metric = "point-to-point", solver = "horn";
  int landmarks = 16384, representatives = 0, iterations = 20, pairs = 0, threads = 0;
  float alpha = 0.8f, max_distance = 0.1f, overlap = 0.0f, unit = RegistrationOptions{}.photogeometric_unit;
  bool mapping_error = true;
};

/// CPU time of the whole process (all threads), in ms: with --threads 1 the work of a registration, independent
/// of how busy a shared machine is.
double processCpuMs() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return 1e3 * double(t.tv_sec) + 1e-6 * double(t.tv_nsec);
}

/// "model name" of /proc/cpuinfo (empty where there is none), for the timing's context.
std::string cpuModel() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("model name", 0) == 0) {
      const auto colon = line.find(':');
      return colon == std::string::npos ? line : line.substr(colon + 2);
    }
  return "";
}

/// numpy's median (tum::median), 0 for no samples so reports never hold NaN.
double median(std::vector<double> v) { return v.empty() ? 0.0 : tum::median(std::move(v)); }

RegistrationCloud prepare(const TumDataset& dataset, const UndistortMap* map, std::size_t i, const LandmarkOptions& lo) {
  RgbdFrame frame = dataset.load(i);
  const PinholeCamera camera = dataset.sensor().camera.ideal();
  if (map) {
    frame.depth = undistortDepth(frame.depth, *map);
    if (!frame.colour.empty()) frame.colour = undistortColour(frame.colour, *map);
  }
  PyramidOptions po;
  po.levels = 1;
  const FramePyramid pyramid = buildFramePyramid(frame.depth, camera, po);
  const Landmarks landmarks = extractLandmarks(pyramid.levels[0].depth, frame.colour, camera, lo, &pyramid.levels[0].normals);
  return makeRegistrationCloud(landmarks, pyramid.levels[0].normals);
}

double mappingErrorMm(const RegistrationCloud& source, const Eigen::Isometry3d& A, const Eigen::Isometry3d& B) {
  double sum = 0.0;
  const Landmarks& l = source.landmarks;
  for (std::size_t i = 0; i < l.size(); ++i) {
    const Eigen::Vector3d p(l.x[i], l.y[i], l.z[i]);
    sum += (A * p - B * p).norm();
  }
  return l.size() ? 1000.0 * sum / l.size() : 0.0;
}

void runBenchIcp(const BenchIcpFlags& f) {
  if (f.threads < 0) fail("bench icp: --threads {} must be >= 0 (0 = all cores)", f.threads);
  std::unique_ptr<tbb::global_control> threads;
  if (f.threads > 0)
    threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, f.threads);
  const TumDataset dataset(f.dataset);
  if (dataset.size() < 2) fail("bench icp: {} has fewer than 2 frames", f.dataset);
  const SensorConfig& sensor = dataset.sensor();
  const std::unique_ptr<UndistortMap> map =
      sensor.camera.distortion.isZero() ? nullptr : std::make_unique<UndistortMap>(makeUndistortMap(sensor.camera));
  LandmarkOptions lo;
  lo.count = f.landmarks;
  RegistrationOptions ro;
  ro.metric = parseRegistrationMetric(f.metric);
  ro.solver = parseRegistrationSolver(f.solver);
  ro.search = f.nn;
  ro.search_options.representatives = f.representatives;
  ro.search_options.overlap = f.overlap;
  ro.alpha = sensor.colour_registered ? f.alpha : 0.0f;
  ro.photogeometric_unit = f.unit;
  ro.max_distance = f.max_distance;
  ro.max_iterations = f.iterations;
  ro.min_translation_step = 0.0;  // always run the stated number of iterations, as Table 1 does
  ro.min_rotation_step = 0.0;
  validate(ro);
  // The reference: the same ICP with an exact search. For the exact backends too the error is measured, not
  // assumed (ties and float rounding may still differ): against the k-d tree, and the k-d tree against brute force.
  RegistrationOptions exact = ro;
  exact.search = ro.search == "kdtree" ? "bf" : "kdtree";

  const std::size_t pairs = f.pairs > 0 ? std::min<std::size_t>(f.pairs, dataset.size() - 1) : dataset.size() - 1;
  std::vector<double> construction, iteration, association, total, cpu, mapping, prepare_ms;
  RegistrationCloud previous = prepare(dataset, map.get(), 0, lo);
  for (std::size_t i = 1; i <= pairs; ++i) {
    Timer t;
    RegistrationCloud current = prepare(dataset, map.get(), i, lo);
    prepare_ms.push_back(t.elapsedMs());
    const double cpu_start = processCpuMs();
    const RegistrationResult r = registerClouds(current, previous, Eigen::Isometry3d::Identity(), ro);
    cpu.push_back(processCpuMs() - cpu_start);
    construction.push_back(r.construction_ms);
    for (double ms : r.iteration_ms) iteration.push_back(ms);
    for (double ms : r.association_ms) association.push_back(ms);
    total.push_back(r.total_ms);
    if (f.mapping_error) {
      const RegistrationResult e = registerClouds(current, previous, Eigen::Isometry3d::Identity(), exact);
      mapping.push_back(mappingErrorMm(current, r.T_target_source, e.T_target_source));
    }
    previous = std::move(current);
  }
  double mean_mapping = 0.0;
  for (double m : mapping) mean_mapping += m / mapping.size();
  nlohmann::json j = {{"dataset", f.dataset},
                            {"nn", f.nn},
                            {"metric", f.metric},
                            {"solver", f.solver},
                            {"alpha", ro.alpha},
                            {"photogeometric_unit", ro.photogeometric_unit},
                            {"landmarks", f.landmarks},
                            {"representatives", f.representatives},
                            {"overlap", f.overlap},
                            {"iterations", f.iterations},
                            {"pairs", pairs},
                            {"construction_ms", median(construction)},
                            {"iteration_ms", median(iteration)},
                            {"association_ms", median(association)},
                            {"total_ms", median(total)},
                            {"cpu_ms", median(cpu)},
                            {"threads", f.threads},
                            {"mapping_error_mm_per_pair", mapping},
                            {"prepare_ms", median(prepare_ms)},
                            {"mapping_error_mm", mean_mapping},
                            {"mapping_reference", exact.search},
                            {"simd", searchSimdPath()},
                            {"cpu_model", cpuModel()}};
  if (!f.mapping_error) j["mapping_error_mm"] = nullptr;  // not computed (--no-mapping-error), not zero
  std::cout << fmt::format(
      "{} pairs, {} landmarks, nn {}, R {}, {} iterations: construction {:.2f} ms, iteration {:.2f} ms (of which "
      "association {:.2f} ms), total {:.2f} ms per pair, CPU {:.2f} ms per pair (medians; landmark preparation {:.2f} ms "
      "not included); mapping error vs exact ({}) {}; SIMD path {}\n",
      pairs, f.landmarks, f.nn, f.representatives, f.iterations, median(construction), median(iteration),
      median(association), median(total), median(cpu), median(prepare_ms), exact.search,
      f.mapping_error ? fmt::format("{:.4f} mm", mean_mapping) : std::string("not computed"), searchSimdPath());
  if (!f.json.empty()) writeFileAtomic(f.json, j.dump(2) + "\n");
}

}  // namespace

void registerBenchCommand(CLI::App& root) {
  CLI::App* bench = root.add_subcommand("bench", "Benchmarks on real data");
  bench->require_subcommand(1);
  registerBenchGridCommand(*bench);
  auto f = std::make_shared<BenchIcpFlags>();
  CLI::App* icp = bench->add_subcommand("icp", "Register consecutive frame pairs (seed 000 Table 1 / Fig. 9-12)");
  icp->add_option("--dataset", f->dataset, "TUM-layout folder")->required();
  icp->add_option("--landmarks", f->landmarks, "Landmarks per frame (16384)");
  icp->add_option("--representatives", f->representatives, "RBC representatives (0 = sqrt(N))");
  icp->add_option("--overlap", f->overlap, "rbc-approx list overlap, in median point-to-representative distances (0)");
  icp->add_option("--iterations", f->iterations, "ICP iterations per pair, always run in full (20)");
  icp->add_option("--nn", f->nn, "bf | kdtree | rbc-exact | rbc-approx (rbc-approx)");
  icp->add_option("--metric", f->metric, "point-to-point | point-to-plane | gicp | nicp (point-to-point)");
  icp->add_option("--solver", f->solver, "horn | gauss-newton | levenberg-marquardt (horn)");
  icp->add_option("--alpha", f->alpha, "Eq. 4 colour weight (0.8; 0 when colour is not registered)");
  icp->add_option("--unit", f->unit, "Metres per unit of Eq. 4's geometric term (0.001 = mm, seed 000)");
  icp->add_option("--max-distance", f->max_distance, "d_max in metres (0.1)");
  icp->add_option("--threads", f->threads, "Worker threads (0 = all cores; 1 makes the CPU time the work)");
  icp->add_flag("!--no-mapping-error", f->mapping_error, "Skip the exact reference registration (profiling)");
  icp->add_option("--pairs", f->pairs, "At most this many pairs (0 = all)");
  icp->add_option("--json", f->json, "Write the figures as JSON");
  icp->callback([f] { runBenchIcp(*f); });
}

}  // namespace rgbdslam::app
