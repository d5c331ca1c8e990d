#pragma once
// `rgbdslam run`: a dataset through a tracker, with outputs (trajectory, run.json, plots) and evaluation.
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "rgbdslam/backend/slam_backend.h"
#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/odometry/tracker.h"

namespace rgbdslam {

/// Everything `rgbdslam run` can be told, with defaults. YAML keys mirror the field names (see
/// docs/configuration.md and `rgbdslam run --print-config`).
struct RunOptions {
  std::string dataset = "synthetic";  ///< a TUM-layout folder, "synthetic[:scene[:trajectory]]", FILE.bag,
                                       ///< freenect://N or openni2://[URI] (pipeline/source_factory.h)
  std::string rgb_topic = "/camera/rgb/image_color";  ///< colour topic of a bag (rgb8 / bgr8)
  std::string depth_topic = "/camera/depth/image";    ///< depth topic of a bag (32FC1 metres or 16UC1 mm)
  std::string groundtruth;             ///< TUM trajectory for ATE/RPE, overriding the source's own (bags have none)
  std::string out = "out";             ///< output folder (created)
  std::string camera;                  ///< preset or camera.yaml overriding the dataset's camera
  int max_frames = 0;                  ///< 0 = all
  int synthetic_frames = 100;          ///< frames generated for a synthetic dataset
  std::string synthetic_noise = "kinect";  ///< none | kinect, for a synthetic dataset
  bool synthetic_write = false;        ///< write the synthetic sequence to out/dataset and read it back (else render on the fly)
  bool skip_bad_frames = false;        ///< log and skip unreadable frames instead of failing
  bool quiet = false;                  ///< no progress line
  bool undistort = true;               ///< undistort depth and colour when the camera has distortion
  double rpe_delta = 1.0;              ///< seconds, for the RPE in run.json
  /// Play the sequence at its timestamps like a live camera: a frame is processed no earlier than its time since
  /// the first frame, and dropped (listed in run.json "dropped_frames") when tracking is more than realtime_slack
  /// seconds behind it.
  bool realtime = false;
  double realtime_slack = 0.0;
  /// MB of heap faulted in before the first frame so that the first frames do not pay page faults (-1: sized
  /// from the camera, 256 bytes per pixel; 0: off).
  int prefault_mb = -1;
  /// MB of TSDF voxel memory (rgbdslam/mapping/voxel_memory.h) faulted in before the first frame, so that the
  /// volumes' growth in the frame loop does not pay first-touch faults (-1: three voxel memory budgets, the
  /// tracker's volume, the open sub-map and the one the back-end closes, or 64 MB without a budget; 0: off).
  int prefault_voxel_mb = -1;
  TrackerConfig tracker;
  BackendOptions backend;  ///< seed 002's back-end (sub-maps, pose graph, loops); on by default
};

struct RunSummary {
  std::size_t frames = 0;            ///< frames tracked (poses written)
  std::size_t skipped = 0;           ///< unreadable frames skipped
  std::size_t tracking_failures = 0;
  double median_ms_per_frame = 0;    ///< front-end time, image reading excluded
  std::optional<double> ate_rmse, rpe_trans_rmse, rpe_rot_deg_rmse;
  Trajectory trajectory;
  nlohmann::json report;             ///< what run.json holds
};

/// Runs the whole sequence. Throws Error for bad input (unless skip_bad_frames covers it); a tracking
/// failure never aborts the run. On an error mid-run the poses so far are still written.
RunSummary runOdometry(const RunOptions& options);

/// Faults `bytes` of heap in and keeps them for the allocations that follow (glibc; elsewhere a no-op), so that a
/// frame loop started next does not pay page faults in its first frames. Returns the milliseconds it took.
double prefaultFrameHeap(std::size_t bytes);
/// How much prefaultFrameHeap() should fault in for frames of width x height: options.prefault_mb, or with -1
/// 256 bytes per pixel (75 MB for VGA).
std::size_t frameHeapPrefaultBytes(const RunOptions& options, int width, int height);
/// How many decoded frames a recorded sequence's reader keeps ready ahead of tracking for frames of width x
/// height: as many as 32 MiB of decoded images hold, 4 to 8 (8 for VGA).
std::size_t readAheadFrames(int width, int height);
/// How much voxel memory to fault in before the first frame: options.prefault_voxel_mb, or with -1 three times
/// tracker.mapping.volume.memory_budget_mb (64 MB when it is 0, no budget).
std::size_t voxelPrefaultBytes(const RunOptions& options);

/// Applies a YAML document (file contents) on top of `options`; unknown keys are an Error naming them.
void applyYamlConfig(const std::string& yaml_text, const std::string& source_name, RunOptions& options);
/// The configuration as JSON (for run.json) and as YAML (for --print-config).
nlohmann::json configToJson(const RunOptions& options);
std::string configToYaml(const RunOptions& options);

}  // namespace rgbdslam
