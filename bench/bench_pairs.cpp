// Per-pair registration errors against ground truth: every consecutive frame pair (i, i+1) of a TUM-layout
// sequence is registered by a fresh tracker (no motion prior: the second frame starts from the identity) and
// the relative pose is compared with the ground truth interpolated at the two colour stamps
// (io/trajectory.h interpolatePose). Prints one row per tracker: median / mean / max rotation (deg) and
// translation (m) error, failures, and the median time per pair. See docs/recovery.md.
//   bench_pairs DATASET_DIR [TRACKER ...]   (default: icp-p2l-projective features features+icp)
// Sequence mode (the landmark-ICP study of docs/registration_benchmark.md): every frame tracked in order by one
// tracker (motion prior, frame-to-frame reference), scored by the ATE (Horn-aligned, like `rgbdslam eval`) and the
// per-pair relative errors, with landmark / registration options set on the command line:
//   bench_pairs DATASET_DIR --sequence [--max-frames N] [--set key=value ...] TRACKER ...
// keys: alpha, unit (photogeometric_unit, m), delta (m), max_distance (m), normal_angle (deg), iterations,
// kernel (none|huber|tukey), kernel_scale, metric, solver, landmarks, reference_landmarks, border, sampling,
// overlap, representatives, motion (none|constant-velocity|...).
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/odometry/frame_to_frame_registration.h"

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/odometry/tracker.h"

using namespace rgbdslam;

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
/// CPU time of the whole process (all threads), ms: the work per frame, whatever the load of a shared machine.
double processCpuMs() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return 1e3 * double(t.tv_sec) + 1e-6 * double(t.tv_nsec);
}
double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / v.size();
}

/// Applies one "key=value" to the landmark-ICP options (the tracker name's defaults are applied first).
void applySetting(const std::string& kv, TrackerConfig& c) {
  const auto eq = kv.find('=');
  if (eq == std::string::npos) fail("--set {}: expected key=value", kv);
  const std::string k = kv.substr(0, eq), v = kv.substr(eq + 1);
  RegistrationOptions& r = c.registration;
  LandmarkOptions& l = c.landmarks;
  if (k == "alpha") r.alpha = std::stof(v);
  else if (k == "unit") r.photogeometric_unit = std::stof(v);
  else if (k == "delta") r.delta = std::stof(v);
  else if (k == "max_distance") r.max_distance = std::stof(v);
  else if (k == "normal_angle") r.max_normal_angle = std::stof(v) * float(M_PI) / 180.0f;
  else if (k == "iterations") r.max_iterations = std::stoi(v);
  else if (k == "kernel") r.kernel = parseRobustKernel(v);
  else if (k == "kernel_scale") r.kernel_scale = std::stod(v);
  else if (k == "metric") r.metric = parseRegistrationMetric(v);
  else if (k == "solver") r.solver = parseRegistrationSolver(v);
  else if (k == "overlap") r.search_options.overlap = std::stof(v);
  else if (k == "representatives") r.search_options.representatives = std::stoi(v);
  else if (k == "search") r.search = v;
  else if (k == "landmarks") l.count = std::stoi(v);
  else if (k == "reference_landmarks") l.reference_count = std::stoi(v);
  else if (k == "border") l.border_fraction = std::stod(v);
  else if (k == "sampling") l.sampling = v;
  else if (k == "min_inlier_ratio") c.min_inlier_ratio = std::stod(v);
  else if (k == "keyframe_translation") c.keyframe_translation = std::stod(v);
  else if (k == "keyframe_rotation_deg") c.keyframe_rotation_deg = std::stod(v);
  else if (k == "keyframe_min_inlier_ratio") c.keyframe_min_inlier_ratio = std::stod(v);
  else if (k == "motion") c.motion_model = parseMotionModel(v);
  else fail("--set {}: unknown key '{}'", kv, k);
}

/// Whole-sequence tracking with one tracker: ATE, per-pair relative errors, median ms per frame.
int runSequence(const TumDataset& dataset, const std::string& tracker_name, const std::vector<std::string>& sets,
                std::size_t max_frames) {
  TrackerConfig config;
  config.name = tracker_name;
  if (!configureRegistrationTracker(config.name, config.registration) && !sets.empty())
    fail("--set applies to the landmark ICP trackers only, not '{}'", tracker_name);
  applyLandmarkTrackerDefaults(config);
  for (const auto& kv : sets) applySetting(kv, config);
  const PinholeCamera& camera = dataset.sensor().camera;
  const bool undistort = !camera.distortion.isZero();
  const UndistortMap map = undistort ? makeUndistortMap(camera) : UndistortMap{};
  auto tracker = sets.empty() ? makeTracker(config, camera)
                              : std::unique_ptr<Tracker>(std::make_unique<FrameToFrameRegistrationTracker>(config, camera));
  Trajectory est;
  std::vector<double> ms, cpu_ms, rot, trans, preprocess_ms, track_ms, iterations;
  Eigen::Isometry3d previous_est, previous_gt;
  bool have_previous = false;
  int failed = 0;
  const std::size_t n = max_frames > 0 ? std::min(max_frames, dataset.size()) : dataset.size();
  for (std::size_t i = 0; i < n; ++i) {
    RgbdFrame f = dataset.load(i);
    if (undistort) {
      f.depth = undistortDepth(f.depth, map);
      if (!f.colour.empty() && dataset.sensor().colour_registered) f.colour = undistortColour(f.colour, map);
    }
    Timer timer;
    const double cpu_start = processCpuMs();
    const TrackingResult r = tracker->track(f);
    ms.push_back(timer.elapsedMs());
    cpu_ms.push_back(processCpuMs() - cpu_start);
    for (const auto& [stage, t] : r.stage_ms) (stage == "preprocess" ? preprocess_ms : track_ms).push_back(t);
    if (i > 0) iterations.push_back(r.iterations);
    if (!r.tracked) ++failed;
    est.push_back({f.timestamp, r.T_world_cam});
    Eigen::Isometry3d T_gt;
    if (interpolatePose(*dataset.groundTruth(), f.timestamp, T_gt)) {
      if (have_previous) {
        const Eigen::Isometry3d E = (previous_gt.inverse() * T_gt).inverse() * (previous_est.inverse() * r.T_world_cam);
        rot.push_back(so3::angle(E.linear()) * 180.0 / M_PI);
        trans.push_back(E.translation().norm());
      }
      previous_gt = T_gt;
      previous_est = r.T_world_cam;
      have_previous = true;
    } else {
      have_previous = false;
    }
  }
  const AteResult ate = computeAte(*dataset.groundTruth(), est);
  std::string label = tracker_name;
  for (const auto& kv : sets) label += " " + kv;
  std::printf("| %s | %.4f | %.3f | %.3f | %.4f | %.4f | %d/%zu | %.1f | %.1f | %.1f | %.1f | %.1f |\n",
              label.c_str(), ate.error.rmse, median(rot), mean(rot), median(trans), mean(trans), failed, n,
              median(ms), median(cpu_ms), median(preprocess_ms), median(track_ms), mean(iterations));
  std::fflush(stdout);
  return 0;
}

}  // namespace

int main(int argc, char** argv) try {
  spdlog::set_level(spdlog::level::warn);
  if (argc >= 3 && std::strcmp(argv[2], "--sequence") == 0) {
    const TumDataset dataset(argv[1]);
    if (!dataset.groundTruth()) fail("{}: no groundtruth.txt", argv[1]);
    std::vector<std::string> sets, names;
    std::size_t max_frames = 0;
    for (int i = 3; i < argc; ++i) {
      if (std::strcmp(argv[i], "--set") == 0 && i + 1 < argc) sets.push_back(argv[++i]);
      else if (std::strcmp(argv[i], "--max-frames") == 0 && i + 1 < argc) max_frames = std::stoul(argv[++i]);
      else names.push_back(argv[i]);
    }
    if (names.empty()) names = {"icp-photogeo-rbc-approx"};
    std::printf("| tracker, settings | ATE rmse (m) | rot median (deg) | rot mean | trans median (m) | trans mean | failed | ms/frame | CPU ms/frame | preprocess ms | track ms | iterations |\n");
    std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for (const auto& name : names) runSequence(dataset, name, sets, max_frames);
    return 0;
  }
  if (argc < 2) {
    std::fprintf(stderr, "usage: bench_pairs DATASET_DIR [TRACKER ...]\n");
    return 2;
  }
  const TumDataset dataset(argv[1]);
  if (!dataset.groundTruth()) fail("{}: no groundtruth.txt", argv[1]);
  std::vector<std::string> trackers;
  for (int i = 2; i < argc; ++i) trackers.push_back(argv[i]);
  if (trackers.empty()) trackers = {"icp-p2l-projective", "features", "features+icp"};
  const PinholeCamera& camera = dataset.sensor().camera;
  const bool undistort = !camera.distortion.isZero();
  const UndistortMap map = undistort ? makeUndistortMap(camera) : UndistortMap{};
  std::vector<RgbdFrame> frames;
  std::vector<Eigen::Isometry3d> gt;
  for (std::size_t i = 0; i < dataset.size(); ++i) {
    RgbdFrame f = dataset.load(i);
    Eigen::Isometry3d T;
    if (!interpolatePose(*dataset.groundTruth(), f.timestamp, T)) continue;  // no ground truth at this stamp
    if (undistort) {
      f.depth = undistortDepth(f.depth, map);
      if (!f.colour.empty() && dataset.sensor().colour_registered) f.colour = undistortColour(f.colour, map);
    }
    frames.push_back(std::move(f));
    gt.push_back(T);
  }
  std::printf("%s: %zu frames with ground truth, %zu pairs\n", argv[1], frames.size(), frames.size() - 1);
  std::printf("| tracker | rot median (deg) | rot mean | rot max | trans median (m) | trans mean | trans max | failed | ms/pair |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& name : trackers) {
    TrackerConfig config;
    config.name = name;
    std::vector<double> rot, trans, ms;
    int failed = 0;
    for (std::size_t i = 0; i + 1 < frames.size(); ++i) {
      auto tracker = makeTracker(config, camera);
      trackAndCommit(*tracker, frames[i]);
      Timer timer;
      const TrackingResult r = tracker->track(frames[i + 1]);
      ms.push_back(timer.elapsedMs());
      if (!r.tracked) ++failed;
      const Eigen::Isometry3d T_rel_est = r.T_world_cam;  // the first frame is the world
      const Eigen::Isometry3d T_rel_gt = gt[i].inverse() * gt[i + 1];
      const Eigen::Isometry3d E = T_rel_gt.inverse() * T_rel_est;
      rot.push_back(so3::angle(E.linear()) * 180.0 / M_PI);
      trans.push_back(E.translation().norm());
    }
    std::printf("| %s | %.3f | %.3f | %.3f | %.4f | %.4f | %.4f | %d/%zu | %.1f |\n", name.c_str(), median(rot),
                mean(rot), *std::max_element(rot.begin(), rot.end()), median(trans), mean(trans),
                *std::max_element(trans.begin(), trans.end()), failed, rot.size(), median(ms));
  }
  return 0;
} catch (const Error& e) {
  std::fprintf(stderr, "bench_pairs: %s\n", e.what());
  return 1;
}
