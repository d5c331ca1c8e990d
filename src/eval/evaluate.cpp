#include "rgbdslam/eval/evaluate.h"
#include "rgbdslam/io/file_io.h"

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <system_error>

#include "rgbdslam/core/error.h"

namespace rgbdslam {
namespace {

}  // namespace

EvaluateFilesResult evaluateFiles(const EvaluateFilesOptions& options) {
  if (options.gt_path.empty()) fail("no ground-truth trajectory given");
  if (options.est_path.empty()) fail("no estimated trajectory given");
  const Trajectory gt = readTumTrajectory(options.gt_path);
  const Trajectory est = readTumTrajectory(options.est_path);

  EvaluateFilesResult result;
  try {
    result.ate = computeAte(gt, est, options.ate);
    result.rpe = computeRpe(gt, est, options.rpe);
  } catch (const Error& e) {
    fail("evaluating '{}' against ground truth '{}': {}", options.est_path, options.gt_path, e.what());
  }
  result.report = formatReport(result.ate, result.rpe);

  namespace fs = std::filesystem;
  if (!options.json_path.empty()) {
    writeFileAtomic(options.json_path, toJson(result.ate, result.rpe).dump(2) + "\n");
    result.written_files.push_back(options.json_path);
  }
  fs::path plot_dir;
  std::string stem;
  if (!options.json_path.empty()) {
    stem = fs::path(options.json_path).stem().string();
    plot_dir = fs::path(options.json_path).parent_path();
  } else {
    stem = fs::path(options.est_path).stem().string();
  }
  if (!options.plot_dir.empty()) {
    plot_dir = options.plot_dir;
    std::error_code ec;
    fs::create_directories(plot_dir, ec);
    if (ec || !fs::is_directory(plot_dir)) fail("cannot create plot folder '{}': {}", options.plot_dir, ec.message());
  }
  if (!options.plot_dir.empty() || !options.json_path.empty()) {
    const std::string trajectory_svg = (plot_dir / (stem + "_trajectory.svg")).string();
    const std::string errors_svg = (plot_dir / (stem + "_errors.svg")).string();
    writeTrajectoryPlotSvg(trajectory_svg, result.ate);
    writeErrorPlotSvg(errors_svg, result.ate, result.rpe);
    result.written_files.push_back(trajectory_svg);
    result.written_files.push_back(errors_svg);
  }
  return result;
}

}  // namespace rgbdslam
