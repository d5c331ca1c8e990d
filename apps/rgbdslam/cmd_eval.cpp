// `rgbdslam eval`: the TUM RGB-D benchmark's ATE (evaluate_ate.py) and fixed-delta RPE
// (evaluate_rpe.py --fixed_delta, all pairs) of an estimated trajectory against ground truth.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <filesystem>
#include <memory>
#include <string>

#include "commands.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/eval/evaluate.h"
#include "rgbdslam/io/file_io.h"

namespace rgbdslam::app {
namespace {

struct EvalArgs {
  std::string gt, est, json, plot_dir;
  double delta = 1.0;
  std::string delta_unit = "s";
  double max_difference = 0.02;
  double offset = 0.0;
  double scale = 1.0;
};

void runEval(const EvalArgs& args) {
  if (!(std::isfinite(args.delta) && args.delta > 0)) fail("--delta must be a positive number, got {}", args.delta);
  if (args.delta_unit != "s" && args.delta_unit != "f")
    fail("--delta-unit must be 's' (seconds) or 'f' (frames), got '{}'", args.delta_unit);
  if (!(std::isfinite(args.max_difference) && args.max_difference > 0))
    fail("--max-difference must be a positive number of seconds, got {}", args.max_difference);
  if (!std::isfinite(args.offset)) fail("--offset must be finite, got {}", args.offset);
  if (!(std::isfinite(args.scale) && args.scale > 0)) fail("--scale must be a positive number, got {}", args.scale);

  // Output paths are checked before anything is computed, with the reason (not errno's last word).
  if (!args.json.empty())
    if (const std::string problem = writeProblem(args.json); !problem.empty()) fail("--json '{}' {}", args.json, problem);
  if (!args.plot_dir.empty()) {
    std::error_code ec;
    if (std::filesystem::exists(args.plot_dir, ec) && !std::filesystem::is_directory(args.plot_dir, ec))
      fail("--plot-dir '{}' is a file, not a folder", args.plot_dir);
  }

  EvaluateFilesOptions options;
  options.gt_path = args.gt;
  options.est_path = args.est;
  options.json_path = args.json;
  options.plot_dir = args.plot_dir;
  options.ate.offset = args.offset;
  options.ate.max_difference = args.max_difference;
  options.ate.scale = args.scale;
  options.rpe.delta = args.delta;
  options.rpe.unit = args.delta_unit == "f" ? DeltaUnit::Frames : DeltaUnit::Seconds;
  options.rpe.offset = args.offset;
  options.rpe.scale = args.scale;

  const EvaluateFilesResult result = evaluateFiles(options);
  fmt::print("{}", result.report);
  for (const std::string& file : result.written_files) spdlog::info("wrote {}", file);
}

}  // namespace

void registerEvalCommand(CLI::App& root) {
  auto args = std::make_shared<EvalArgs>();
  CLI::App* cmd = root.add_subcommand(
      "eval",
      "ATE and RPE of an estimated trajectory against ground truth, exactly as the TUM RGB-D benchmark's "
      "evaluate_ate.py and evaluate_rpe.py --fixed_delta compute them (all RPE pairs, no subsampling)");
  cmd->add_option("--gt", args->gt, "ground-truth trajectory (TUM format: timestamp tx ty tz qx qy qz qw)")
      ->required();
  cmd->add_option("--est", args->est, "estimated trajectory (TUM format)")->required();
  cmd->add_option("--delta", args->delta, "RPE pair distance, in --delta-unit")->capture_default_str();
  cmd->add_option("--delta-unit", args->delta_unit, "unit of --delta: s (seconds) or f (frames)")
      ->capture_default_str();
  cmd->add_option("--max-difference", args->max_difference,
                  "ATE association window in seconds (evaluate_ate.py --max_difference)")
      ->capture_default_str();
  cmd->add_option("--offset", args->offset, "time offset added to the estimate's stamps, seconds")
      ->capture_default_str();
  cmd->add_option("--scale", args->scale, "scale applied to the estimate's translations")->capture_default_str();
  cmd->add_option("--json", args->json, "write the metrics as JSON here (plots go next to it)");
  cmd->add_option("--plot-dir", args->plot_dir, "write the SVG plots into this folder");
  cmd->callback([args] { runEval(*args); });
}

}  // namespace rgbdslam::app
