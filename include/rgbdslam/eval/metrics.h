#pragma once
// The TUM RGB-D benchmark metrics, reproducing evaluate_ate.py and evaluate_rpe.py exactly
// (Sturm et al., IROS 2012).
#include <Eigen/Geometry>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "rgbdslam/io/trajectory.h"

namespace rgbdslam {

/// rmse, mean, median, std (population, as numpy.std), min, max of a list of errors; all zero if empty.
struct ErrorStats {
  double rmse = 0, mean = 0, median = 0, std = 0, min = 0, max = 0;
  static ErrorStats of(const std::vector<double>& errors);
};

struct AteOptions {
  double offset = 0.0;          ///< added to estimate stamps (evaluate_ate.py --offset)
  double max_difference = 0.02;  ///< association window in seconds (--max_difference)
  double scale = 1.0;            ///< applied to estimate positions (--scale)
};

struct AteResult {
  std::size_t pairs = 0;
  ErrorStats error;                  ///< metres
  Eigen::Isometry3d T_gt_est;        ///< Horn alignment applied to the (scaled) estimate positions
  std::vector<double> stamps;        ///< ground-truth stamp of each pair
  std::vector<double> errors;        ///< per pair, metres
  std::vector<Eigen::Vector3d> gt_positions, est_aligned_positions;
};
/// Inputs may be unsorted; like the scripts' dicts, a later duplicate stamp replaces an earlier one.
/// Association is associate.py's greedy rule (see tum_tools.h); only positions are used.
/// Throws Error if fewer than 3 stamps associate (Horn's alignment needs 3).
AteResult computeAte(const Trajectory& gt, const Trajectory& est, const AteOptions& options = {});

enum class DeltaUnit { Seconds, Frames };
struct RpeOptions {
  double delta = 1.0;
  DeltaUnit unit = DeltaUnit::Seconds;
  double offset = 0.0;
  double scale = 1.0;
};
struct RpeResult {
  std::size_t pairs = 0;
  ErrorStats trans;    ///< metres per delta
  ErrorStats rot_deg;  ///< degrees per delta
  std::vector<double> stamps;  ///< estimate stamp i of each pair
  std::vector<double> trans_errors, rot_errors_deg;
  /// A diagnostic beyond the script: a fixed rotation between the estimate's camera frame and the ground
  /// truth's (a principal point or hand-eye calibration that differs) adds about |rotation over delta| x its angle
  /// to every pair's rotation error, which on fast rotation can outweigh the tracking error itself. The rotation
  /// R_gtcam_estcam that best maps the pairs' relative rotations onto the ground truth's (A_i = R B_i R^T: the
  /// rotation part of the hand-eye problem AX = XB, by least squares on the pairs' rotation errors), its angle and
  /// how well it is determined, and the rotation errors of the same pairs once it is applied.
  Eigen::Matrix3d R_gtcam_estcam = Eigen::Matrix3d::Identity();
  double camera_offset_deg = 0.0;
  double camera_offset_sigma_deg = 0.0;  ///< its largest standard deviation (how well the pairs determine it)
  ErrorStats rot_deg_camera_aligned;
};
/// Fixed-delta RPE over all pairs (evaluate_rpe.py --fixed_delta with no random subsampling: the
/// script samples 10000 pairs at random when there are more, which makes it irreproducible).
/// Pair (i, j = closest(index_i + delta)) is dropped when j is the last estimate index, or when either
/// estimate stamp (+ offset) is more than twice the median ground-truth interval from its closest
/// ground-truth stamp. Rotation errors use the script's arccos((trace - 1) / 2), which resolves angles
/// near zero only to ~1e-8 rad: per-pair rotation errors of near-identical motions are rounding noise
/// of that size, in the script as here. Throws Error if fewer than 2 stamps overlap or fewer than 2 pairs remain.
RpeResult computeRpe(const Trajectory& gt, const Trajectory& est, const RpeOptions& options = {});

/// JSON with keys ate.{pairs,rmse,mean,median,std,min,max}, rpe.pairs, rpe.trans.{...}, rpe.rot_deg.{...}.
nlohmann::json toJson(const AteResult& ate, const RpeResult& rpe);
/// Human-readable report, one metric per line.
std::string formatReport(const AteResult& ate, const RpeResult& rpe);

/// SVG plots: top view (x-y of gt and aligned estimate) and error over time. Atomic writes.
void writeTrajectoryPlotSvg(const std::string& path, const AteResult& ate);
void writeErrorPlotSvg(const std::string& path, const AteResult& ate, const RpeResult& rpe);

}  // namespace rgbdslam
