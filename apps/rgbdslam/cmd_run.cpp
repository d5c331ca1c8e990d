// `rgbdslam run`: track a sequence and write trajectory.txt, run.json and plots.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <memory>
#include <sstream>

#include "commands.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/report/report.h"
#include "rgbdslam/core/interrupt.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/io/output_folder.h"
#include "rgbdslam/pipeline/config.h"

namespace rgbdslam::app {
namespace {

/// Files `rgbdslam run` may write into its output folder (view_* = view_0.png, ...); a new run removes them,
/// and whatever the previous run.json lists under "outputs", before it starts.
const std::vector<std::string> kRunOutputNames = {
    "trajectory.txt", "odometry_trajectory.txt", "groundtruth.txt", "run.json",   "mesh.ply",
    "odometry_mesh.ply", "cloud.ply",           "graph.g2o",       "targets.txt", "trajectory.svg",
    "errors.svg",     "report.html", "view_*"};

struct RunFlags {
  std::string config_file, dataset, out, tracker, camera, noise, rgb_topic, depth_topic, groundtruth;
  int max_frames = 0, synthetic_frames = 0;
  bool skip_bad_frames = false, quiet = false, no_undistort = false, print_config = false, list_trackers = false;
  bool no_backend = false, sync = false;
  bool mask_moving = false, realtime = false;
  bool synthetic_write = false;
  bool no_report = false;
};


void execute(CLI::App& cmd, const RunFlags& flags) {
  RunOptions options;
  if (!flags.config_file.empty()) applyYamlConfig(readTextFile(flags.config_file, "configuration file"), flags.config_file, options);
  // Flags given on the command line override the file.
  if (cmd.count("--dataset")) options.dataset = flags.dataset;
  if (cmd.count("--out")) options.out = flags.out;
  if (cmd.count("--tracker")) options.tracker.name = flags.tracker;
  if (cmd.count("--camera")) options.camera = flags.camera;
  if (cmd.count("--rgb-topic")) options.rgb_topic = flags.rgb_topic;
  if (cmd.count("--depth-topic")) options.depth_topic = flags.depth_topic;
  if (cmd.count("--groundtruth")) options.groundtruth = flags.groundtruth;
  if (cmd.count("--max-frames")) options.max_frames = flags.max_frames;
  if (cmd.count("--synthetic-frames")) options.synthetic_frames = flags.synthetic_frames;
  if (cmd.count("--synthetic-noise")) options.synthetic_noise = flags.noise;
  if (flags.synthetic_write) options.synthetic_write = true;
  if (flags.skip_bad_frames) options.skip_bad_frames = true;
  if (flags.quiet) options.quiet = true;
  if (flags.no_undistort) options.undistort = false;
  if (flags.list_trackers) {
    for (const TrackerEntry& e : trackerRegistry()) std::cout << fmt::format("{:<26} {}\n", e.name, e.description);
    return;
  }
  if (flags.no_backend) options.backend.enabled = false;
  if (flags.sync) options.backend.sync = true;
  if (flags.mask_moving) options.tracker.mask_moving = true;
  if (flags.realtime) options.realtime = true;
  // The flags are checked exactly like the file's keys (range, finiteness), before anything runs.
  validate(options);
  if (flags.print_config) {
    std::cout << configToYaml(options);
    return;
  }
  if (options.quiet) spdlog::set_level(spdlog::level::warn);
  // The output folder is proved writable before any frame is read, and the previous run's files go first, so
  // that a failed run cannot leave an earlier run's mesh, views or trajectory looking like its own.
  OutputFolder out(options.out);
  for (const auto& removed : out.removePreviousRun(kRunOutputNames))
    spdlog::debug("removed the previous run's {}", removed);
  const RunSummary summary = runOdometry(options);
  std::cout << "frames " << summary.frames << ", tracking failures " << summary.tracking_failures
            << ", skipped " << summary.skipped << ", median " << fmt::format("{:.2f}", summary.median_ms_per_frame)
            << " ms/frame\n";
  if (summary.ate_rmse) std::cout << fmt::format("ATE rmse {:.6f} m", *summary.ate_rmse);
  if (summary.rpe_trans_rmse)
    std::cout << fmt::format(", RPE trans rmse {:.6f} m, RPE rot rmse {:.4f} deg", *summary.rpe_trans_rmse,
                             *summary.rpe_rot_deg_rmse);
  else if (summary.ate_rmse)
    std::cout << " (no RPE: the sequence is shorter than the RPE interval, see run.json)";
  if (summary.ate_rmse) std::cout << "\n";
  std::string report_note;
  if (!flags.no_report) {
    // OUT/report.html (docs/report.md). A missing three.js or an unreadable output skips it; the run stands.
    try {
      ReportOptions report;
      report.runs = {options.out};
      report.out = (std::filesystem::path(options.out) / "report.html").string();
      writeReport(report);
      report_note = ", report.html";
    } catch (const Error& e) {
      spdlog::warn("report.html skipped: {}", e.what());
    }
  }
  // Only what this run wrote and what is there (run.json "outputs").
  std::vector<std::string> names;
  std::function<void(const nlohmann::json&)> collect = [&](const nlohmann::json& j) {
    if (j.is_string()) {
      std::error_code ec;
      const std::filesystem::path p(j.get<std::string>());
      if (std::filesystem::is_regular_file(p, ec) &&
          std::find(names.begin(), names.end(), p.filename().string()) == names.end())
        names.push_back(p.filename().string());
    } else if (j.is_array() || j.is_object()) {
      for (const auto& v : j) collect(v);
    }
  };
  if (summary.report.contains("outputs")) collect(summary.report.at("outputs"));
  if (std::filesystem::is_regular_file(out.file("run.json"))) names.push_back("run.json");
  if (!report_note.empty()) names.push_back("report.html");
  std::string list;
  for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
  std::cout << "outputs in " << options.out << " (" << (list.empty() ? "none" : list) << ")\n";
  if (interruptRequested()) {  // partial results written; exit like a process ended by that signal
    std::cout << "interrupted by " << interruptSignalName() << " after " << summary.frames << " frames\n";
    std::cout.flush();
    std::exit(128 + interruptSignal());
  }
}

}  // namespace

void registerRunCommand(CLI::App& root) {
  auto flags = std::make_shared<RunFlags>();
  CLI::App* cmd = root.add_subcommand("run", "Track an RGB-D sequence; writes trajectory.txt, run.json and plots");
  cmd->add_option("--dataset", flags->dataset,
                  "TUM-layout folder, synthetic[:scene[:trajectory]] (default: synthetic = room, handheld), FILE.bag "
                  "(ROS 1, TUM layout), freenect://N (Kinect v1) or openni2://[URI] (OpenNI2 device or .oni)");
  cmd->add_option("--rgb-topic", flags->rgb_topic, "Colour topic of a bag (default /camera/rgb/image_color)");
  cmd->add_option("--depth-topic", flags->depth_topic,
                  "Depth topic of a bag, 32FC1 metres or 16UC1 millimetres (default /camera/depth/image)");
  cmd->add_option("--groundtruth", flags->groundtruth,
                  "TUM trajectory for ATE/RPE in run.json (replaces the folder's groundtruth.txt; bags have none)");
  cmd->add_option("--out", flags->out, "Output folder (default: out)");
  cmd->add_option("--config", flags->config_file, "YAML configuration (see --print-config); flags override it");
  cmd->add_option("--tracker", flags->tracker, "Tracker name (default: tsdf)");
  cmd->add_option("--camera", flags->camera, "Camera preset (tum_fr1, tum_fr2, tum_fr3, 7scenes, icl_nuim) or camera.yaml");
  cmd->add_option("--max-frames", flags->max_frames, "Process at most N frames (0 = all)");
  cmd->add_option("--synthetic-frames", flags->synthetic_frames, "Frames to generate for a synthetic dataset (100)");
  cmd->add_option("--synthetic-noise", flags->noise, "none | kinect, for a synthetic dataset (kinect)");
  cmd->add_flag("--synthetic-write", flags->synthetic_write,
                "Write the synthetic sequence to OUT/dataset (TUM layout) and read it back, instead of rendering on the fly");
  cmd->add_flag("--skip-bad-frames", flags->skip_bad_frames, "Log and skip unreadable frames instead of failing");
  cmd->add_flag("--quiet", flags->quiet, "No progress output");
  cmd->add_flag("--no-undistort", flags->no_undistort, "Use images as they are even if the camera has distortion");
  cmd->add_flag("--no-backend", flags->no_backend, "Odometry only: no sub-maps, pose graph or loop closure");
  cmd->add_flag("--sync", flags->sync, "Run the back-end's handlers on the main thread (bit-identical runs)");
  cmd->add_flag("--mask-moving", flags->mask_moving,
                "Mask moving people/objects out of tracking (tracker.mask_moving); writes targets.txt");
  cmd->add_flag("--realtime", flags->realtime,
                "Play the sequence at its timestamps like a live camera; frames tracking cannot keep up with are dropped "
                "(listed in run.json dropped_frames)");
  cmd->add_flag("--no-report", flags->no_report, "Do not write OUT/report.html (the offline HTML report)");
  cmd->add_flag("--print-config", flags->print_config, "Print the resolved configuration as YAML and exit");
  cmd->add_flag("--list-trackers", flags->list_trackers, "Print the trackers --tracker accepts, each with a one-line description, and exit");
  cmd->callback([cmd, flags] { execute(*cmd, *flags); });
}

}  // namespace rgbdslam::app
