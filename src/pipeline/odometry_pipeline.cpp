#include "rgbdslam/pipeline/odometry_pipeline.h"

#include <spdlog/spdlog.h>
#include <tbb/version.h>

#include <Eigen/Core>
#include <algorithm>
#include <cstring>
#include <malloc.h>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/core/version.hpp>

#include "rgbdslam/core/error.h"
#include "rgbdslam/eval/tum_tools.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/io/frame_source.h"
#include "rgbdslam/pipeline/slam_backend_runner.h"
#include "rgbdslam/pipeline/source_factory.h"
#include "rgbdslam/odometry/recovery.h"
#include "rgbdslam/odometry/masking_tracker.h"
#include "rgbdslam/synth/generator.h"
#include "rgbdslam/synth/synthetic_source.h"
#include "map_outputs.h"

namespace fs = std::filesystem;

namespace rgbdslam {
namespace {

/// numpy's median (tum::median), 0 for no samples so reports never hold NaN.
double median(std::vector<double> v) { return v.empty() ? 0.0 : tum::median(std::move(v)); }

double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0.0 : s / v.size();
}

/// A /proc/self/status field in MiB (Linux), 0 when unavailable.
double procStatusMb(const char* field) {
  std::ifstream status("/proc/self/status");
  std::string line;
  const std::size_t n = std::strlen(field);
  while (std::getline(status, line))
    if (line.compare(0, n, field) == 0) return std::stod(line.substr(n)) / 1024.0;
  return 0.0;
}
/// Peak resident set size of this process in MiB.
double peakRssMb() { return procStatusMb("VmHWM:"); }
/// Current resident set size of this process in MiB.
double rssMb() { return procStatusMb("VmRSS:"); }
/// Bytes malloc has handed out and not had back, in MiB (glibc): RSS above it is allocator slack.
double heapInUseMb() {
#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 33))
  const struct mallinfo2 info = mallinfo2();
  return double(info.uordblks + info.hblkhd) / 1048576.0;
#else
  return 0.0;
#endif
}

nlohmann::json versions() {
  return {{"rgbdslam", RGBDSLAM_VERSION_STRING},
          {"compiler", __VERSION__},
          {"eigen", fmt::format("{}.{}.{}", EIGEN_WORLD_VERSION, EIGEN_MAJOR_VERSION, EIGEN_MINOR_VERSION)},
          {"opencv", CV_VERSION},
          {"tbb", fmt::format("{}.{}", TBB_VERSION_MAJOR, TBB_VERSION_MINOR)}};
}

}  // namespace

RunSummary runOdometry(const RunOptions& options) {
  RunSummary summary;
  nlohmann::json& report = summary.report;
  report["status"] = "running";
  report["versions"] = versions();
  report["config"] = configToJson(options);

  std::error_code ec;
  fs::create_directories(options.out, ec);
  if (ec) fail("cannot create output folder {}: {}", options.out, ec.message());

  const std::unique_ptr<FrameSource> source = openFrameSource(options, report);
  const FrameSource& dataset = *source;
  const std::string& folder = dataset.name();
  const SensorConfig& sensor = dataset.sensor();
  const bool undistort = options.undistort && !sensor.camera.distortion.isZero();
  const UndistortMap undistort_map = undistort ? makeUndistortMap(sensor.camera) : UndistortMap{};
  report["dataset"] = {{"folder", folder},
                       {"frames_available", dataset.size()},
                       {"camera_source", dataset.sensorSource()},
                       {"camera",
                        {{"name", sensor.name},
                         {"width", sensor.camera.width},
                         {"height", sensor.camera.height},
                         {"fx", sensor.camera.fx},
                         {"fy", sensor.camera.fy},
                         {"cx", sensor.camera.cx},
                         {"cy", sensor.camera.cy},
                         {"undistorted", undistort},
                         {"depth_scale", sensor.depth.scale},
                         {"colour_registered", sensor.colour_registered}}}};

  TrackerConfig tracker_config = options.tracker;
  if (!sensor.colour_registered && tracker_config.mapping.photometric_weight > 0.0f) {
    // Colour from another, uncalibrated camera (7-Scenes): an intensity residual would pull the pose towards
    // the colour camera's misalignment.
    spdlog::warn("the colour images are not registered to depth (colour_registered: false): the tracker's "
                 "photometric term (tracker.mapping.photometric_weight) is off");
    tracker_config.mapping.photometric_weight = 0.0f;
    report["photometric_term"] = "off: colour not registered to depth";
  }
  std::unique_ptr<Tracker> tracker = makeTracker(tracker_config, sensor.camera);
  // The map outputs come from the frame-to-model tracker itself, whatever wraps it below.
  const auto* mapper = dynamic_cast<const FrameToModelTracker*>(tracker.get());
  MaskingTracker* masking = nullptr;  // moving people/objects masked out of tracking (seed 003 Sect. III-E)
  if (options.tracker.mask_moving) {
    auto wrapped = std::make_unique<MaskingTracker>(std::move(tracker), sensor.camera, options.tracker.mask);
    masking = wrapped.get();
    tracker = std::move(wrapped);
  }
  tracker = withRecovery(std::move(tracker), options.tracker, sensor.camera);  // recovery.h; on by default
  report["tracker"] = tracker->name();
  const std::size_t n = options.max_frames > 0 ? std::min<std::size_t>(dataset.size(), options.max_frames)
                                                 : dataset.size();
  spdlog::info("{}: {} frames, camera {} ({}), tracker {}", folder, n, sensor.name, dataset.sensorSource(),
               tracker->name());

  SlamBackendRunner backend(options, sensor.camera);  // seed 002's back-end (off with --no-backend)
  std::map<std::string, std::vector<double>> stage_ms;
  std::vector<double> track_integrate_raycast_ms;  ///< per frame, for trackers with a dense map (tsdf)
  std::vector<double> frame_ms;
  nlohmann::json skipped = nlohmann::json::array(), failures = nlohmann::json::array();
  nlohmann::json recovered = nlohmann::json::array();
  nlohmann::json rss_samples = nlohmann::json::array();
  constexpr std::size_t kRssSampleFrames = 250;
  const std::string trajectory_path = (fs::path(options.out) / "trajectory.txt").string();
  const std::string header = fmt::format("rgbdslam {} tracker {} on {}", RGBDSLAM_VERSION_STRING, tracker->name(),
                                         folder);
  Timer wall, progress_timer;
  std::string error;
  try {
    for (std::size_t i = 0; i < n; ++i) {
      Timer io_timer;
      RgbdFrame frame;
      try {
        frame = dataset.load(i);
      } catch (const Error& e) {
        if (!options.skip_bad_frames) throw;
        spdlog::warn("skipping frame {}: {}", i, e.what());
        skipped.push_back({{"index", i}, {"reason", e.what()}});
        ++summary.skipped;
        continue;
      }
      stage_ms["io"].push_back(io_timer.elapsedMs());
      Timer frame_timer;
      if (undistort) {
        Timer t;
        frame.depth = undistortDepth(frame.depth, undistort_map);
        if (tracker->usesColour() && !frame.colour.empty() && sensor.colour_registered)
          frame.colour = undistortColour(frame.colour, undistort_map);
        stage_ms["undistort"].push_back(t.elapsedMs());
      }
      const TrackingResult r = tracker->track(frame);
      frame_ms.push_back(frame_timer.elapsedMs());
      double mapping_ms = 0.0;
      int mapping_stages = 0;
      for (const auto& [stage, ms] : r.stage_ms) {
        stage_ms[stage].push_back(ms);
        if (stage == "track" || stage == "integrate" || stage == "raycast") mapping_ms += ms, ++mapping_stages;
      }
      if (mapping_stages == 3) track_integrate_raycast_ms.push_back(mapping_ms);
      if (r.recovered) {
        recovered.push_back({{"index", i}, {"timestamp", frame.timestamp}, {"reason", r.message}});
        spdlog::warn("frame {} ({:.6f}): {}", i, frame.timestamp, r.message);
      }
      if (!r.tracked) {
        ++summary.tracking_failures;
        failures.push_back({{"index", i}, {"timestamp", frame.timestamp}, {"reason", r.message}});
        spdlog::warn("frame {} ({:.6f}): tracking failed ({}); continuing from the motion model", i, frame.timestamp,
                     r.message);
      }
      summary.trajectory.push_back({frame.timestamp, r.T_world_cam});
      backend.addFrame(frame, r.T_world_cam, frame_ms.back());
      if ((i + 1) % kRssSampleFrames == 0 || i + 1 == n) {  // where the memory goes over a long run
        nlohmann::json sample = {{"frame", i + 1}, {"rss_mb", rssMb()}, {"heap_in_use_mb", heapInUseMb()}};
        if (mapper) sample["map_ram_mb"] = mapper->volume().stats().ram_bytes / 1048576.0;
        rss_samples.push_back(sample);
      }
      if (!options.quiet && (progress_timer.elapsedMs() > 2000.0 || i + 1 == n)) {
        progress_timer.reset();
        const double fps = (i + 1) / (wall.elapsedMs() / 1000.0);
        spdlog::info("frame {}/{}  {:.1f} frames/s  ETA {:.0f} s", i + 1, n, fps, (n - i - 1) / std::max(fps, 1e-9));
      }
    }
  } catch (const Error& e) {
    error = e.what();
  }
  summary.frames = summary.trajectory.size();
  const double peak_rss_frames_mb = peakRssMb();  // before the back-end's finish and the map outputs
  if (error.empty() && backend.finish(summary.trajectory, dataset.groundTruth(), options.rpe_delta, report))
    report["outputs"]["backend"] = report["backend"]["outputs"];
  if (!summary.trajectory.empty()) writeTumTrajectory(trajectory_path, summary.trajectory, header);

  summary.median_ms_per_frame = median(frame_ms);
  report["frames"] = summary.frames;
  report["frames_skipped"] = skipped;
  report["tracking_failures"] = failures;
  report["recovered_frames"] = recovered;
  nlohmann::json stages;
  for (const auto& [stage, v] : stage_ms) stages[stage] = {{"median_ms", median(v)}, {"mean_ms", mean(v)}};
  report["timing"] = {{"median_ms_per_frame", summary.median_ms_per_frame},
                      {"mean_ms_per_frame", mean(frame_ms)},
                      {"wall_s", wall.elapsedMs() / 1000.0},
                      {"note", "per-frame time excludes reading images from disk (stage 'io')"},
                      {"stages", stages}};
  // The dense-mapping budget (docs/mapping.md) is the median of each frame's sum, not the sum of the medians.
  if (!track_integrate_raycast_ms.empty())
    report["timing"]["median_ms_track_integrate_raycast"] = median(track_integrate_raycast_ms);
  report["outputs"] = {{"trajectory", trajectory_path}};
  if (synth::isSyntheticSpec(options.dataset) && !options.synthetic_write && dataset.groundTruth()) {
    // Rendered in memory: the exact ground truth goes next to the trajectory, for `rgbdslam eval`.
    const std::string groundtruth_path = (fs::path(options.out) / "groundtruth.txt").string();
    writeTumTrajectory(groundtruth_path, *dataset.groundTruth(), "ground truth of " + folder);
    report["outputs"]["groundtruth"] = groundtruth_path;
  }
  if (mapper && error.empty())
    writeMapOutputs(*mapper, options.tracker.mapping, summary.trajectory, sensor.camera, options.out, report);
  // Whole process (images, tracker, map, back-end, outputs); the map's own RAM is in report["map"].
  report["memory"] = {{"peak_rss_mb", peakRssMb()},
                      {"peak_rss_mb_frames", peak_rss_frames_mb},
                      {"samples", rss_samples},
                      {"note", "peak_rss_mb: whole process, mesh and back-end outputs included; peak_rss_mb_frames: "
                               "at the end of the frame loop; samples: current RSS, malloc's bytes in use and the TSDF's RAM "
                               "every 250 frames"}};
  if (masking) {
    const std::string targets_path = (fs::path(options.out) / "targets.txt").string();
    writeTargets(targets_path, masking->targets().history(), header);
    report["outputs"]["targets"] = targets_path;
    report["targets"] = {{"count", masking->targets().targetCount()},
                         {"samples", masking->targets().history().size()},
                         {"retracked_frames", masking->retrackedFrames()},
                         {"mean_masked_fraction", summary.frames ? double(masking->maskedPixels()) /
                                                                       (double(summary.frames) * sensor.camera.width *
                                                                        sensor.camera.height)
                                                                 : 0.0}};
  }

  if (error.empty() && dataset.groundTruth() && summary.trajectory.size() >= 3) {
    // ATE and RPE are independent: a sequence shorter than the RPE interval still gets its ATE.
    try {
      const AteResult ate = computeAte(*dataset.groundTruth(), summary.trajectory);
      report["ate"] = toJson(ate, RpeResult{}).at("ate");
      summary.ate_rmse = ate.error.rmse;
      RpeResult rpe;
      try {
        RpeOptions rpe_options;
        rpe_options.delta = options.rpe_delta;
        rpe = computeRpe(*dataset.groundTruth(), summary.trajectory, rpe_options);
        report["rpe"] = toJson(ate, rpe).at("rpe");
        report["rpe"]["delta_s"] = options.rpe_delta;
        summary.rpe_trans_rmse = rpe.trans.rmse;
        summary.rpe_rot_deg_rmse = rpe.rot_deg.rmse;
      } catch (const Error& e) {
        spdlog::warn("no RPE: {}", e.what());
        report["rpe_error"] = e.what();
      }
      const std::string plot_traj = (fs::path(options.out) / "trajectory.svg").string();
      const std::string plot_err = (fs::path(options.out) / "errors.svg").string();
      writeTrajectoryPlotSvg(plot_traj, ate);
      writeErrorPlotSvg(plot_err, ate, rpe);
      report["outputs"]["plots"] = {plot_traj, plot_err};
      spdlog::info("ATE rmse {:.4f} m over {} poses{}; median {:.1f} ms/frame", ate.error.rmse, ate.pairs,
                   rpe.pairs ? fmt::format("; RPE ({:g} s) {:.4f} m, {:.3f} deg", options.rpe_delta, rpe.trans.rmse,
                                           rpe.rot_deg.rmse)
                             : std::string(),
                   summary.median_ms_per_frame);
    } catch (const Error& e) {
      spdlog::warn("evaluation against ground truth failed: {}", e.what());
      report["evaluation_error"] = e.what();
    }
  }
  report["status"] = error.empty() ? "completed" : "failed";
  if (!error.empty()) report["error"] = error;
  writeFileAtomic((fs::path(options.out) / "run.json").string(), report.dump(2) + "\n");
  if (!error.empty()) fail("{} (the {} poses before it are in {})", error, summary.frames, trajectory_path);
  return summary;
}

}  // namespace rgbdslam
