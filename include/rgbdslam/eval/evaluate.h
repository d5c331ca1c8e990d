#pragma once
// File-level evaluation behind `rgbdslam eval`: read two TUM trajectories, compute ATE and RPE,
// optionally write the JSON summary and the SVG plots.
#include <string>
#include <vector>

#include "rgbdslam/eval/metrics.h"

namespace rgbdslam {

struct EvaluateFilesOptions {
  std::string gt_path, est_path;
  AteOptions ate;
  RpeOptions rpe;
  std::string json_path;  ///< empty: no JSON
  /// Plots go into plot_dir when it is set (created if missing), else next to json_path; none if both
  /// are empty. Names: <stem>_trajectory.svg and <stem>_errors.svg, stem = JSON file stem, or the
  /// estimate file's stem when there is no JSON.
  std::string plot_dir;
};

struct EvaluateFilesResult {
  AteResult ate;
  RpeResult rpe;
  std::string report;                      ///< formatReport(ate, rpe)
  std::vector<std::string> written_files;  ///< JSON and plots, in the order written
};

/// Throws Error naming the file for unreadable/empty trajectories, no association, failing writes.
EvaluateFilesResult evaluateFiles(const EvaluateFilesOptions& options);

}  // namespace rgbdslam
