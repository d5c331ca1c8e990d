// ATE and RPE as the TUM RGB-D benchmark scripts compute them (evaluate_ate.py, evaluate_rpe.py;
// Sturm et al., IROS 2012). Every step follows the scripts; see tum_tools.h for the shared pieces.
#include "rgbdslam/eval/metrics.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <numbers>
#include <set>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"
#include "rgbdslam/eval/tum_tools.h"

namespace rgbdslam {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

// The scripts hold trajectories in a dict keyed by timestamp and sort its keys: sort by time and let
// a later duplicate replace an earlier one. In-memory trajectories need not be sorted.
Trajectory asTumDict(const Trajectory& trajectory, const char* what) {
  for (const StampedPose& p : trajectory)
    if (!std::isfinite(p.timestamp)) fail("{} trajectory has a non-finite timestamp", what);
  std::vector<std::size_t> order(trajectory.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return trajectory[a].timestamp < trajectory[b].timestamp; });
  Trajectory sorted;
  sorted.reserve(order.size());
  for (std::size_t i : order) {
    if (!sorted.empty() && sorted.back().timestamp == trajectory[i].timestamp)
      sorted.back() = trajectory[i];  // stable order: i came later in the input
    else
      sorted.push_back(trajectory[i]);
  }
  return sorted;
}

std::vector<double> stampsOf(const Trajectory& trajectory) {
  std::vector<double> stamps;
  stamps.reserve(trajectory.size());
  for (const StampedPose& p : trajectory) stamps.push_back(p.timestamp);
  return stamps;
}

void requireFinite(double value, const char* name) {
  if (!std::isfinite(value)) fail("evaluation option {} must be finite, got {}", name, value);
}

// evaluate_rpe.py transform44 as a 4x4 matrix (the rotation was built by the same formula on reading).
Eigen::Matrix4d matrixOf(const Eigen::Isometry3d& T) { return T.matrix(); }

// ominus(a, b) = inv(a) * b, with a general 4x4 inverse like numpy.linalg.inv (LU, partial pivoting).
Eigen::Matrix4d ominus(const Eigen::Matrix4d& a, const Eigen::Matrix4d& b) { return a.partialPivLu().inverse() * b; }

Eigen::Matrix4d scaleTranslation(Eigen::Matrix4d a, double scalar) {
  a.block<3, 1>(0, 3) *= scalar;
  return a;
}

double computeAngle(const Eigen::Matrix4d& transform) {
  // "an invitation to 3-d vision, p 27", as in the script: acos of the clamped trace formula.
  const double c = (transform.block<3, 3>(0, 0).trace() - 1.0) / 2.0;
  return std::acos(std::min(1.0, std::max(-1.0, c)));
}

/// The camera-frame rotation X = exp(w) that minimises the pairs' squared rotation errors
/// |log(A_i^T X B_i X^T)|^2, by Levenberg-Marquardt from X = I with a numeric Jacobian. `sigma_rad`: the largest
/// standard deviation of the solution (the residuals' variance through the inverse Gauss-Newton Hessian). The pairs
/// often hardly determine X (a rotation about the only axis a trajectory turns about commutes with its motion; on
/// 100 frames of fr1/rpy sigma is several degrees): the aligned errors are then the figure to read, not X.
Eigen::Matrix3d cameraFrameRotation(const std::vector<Eigen::Matrix3d>& A, const std::vector<Eigen::Matrix3d>& B,
                                    double& sigma_rad) {
  const auto residuals = [&](const Eigen::Vector3d& w) {
    const Eigen::Matrix3d X = so3::exp(w);
    Eigen::VectorXd r(3 * A.size());
    for (std::size_t i = 0; i < A.size(); ++i)
      r.segment<3>(3 * i) = so3::log(A[i].transpose() * X * B[i] * X.transpose());
    return r;
  };
  const auto jacobian = [&](const Eigen::Vector3d& w) {
    Eigen::MatrixXd J(3 * A.size(), 3);
    constexpr double h = 1e-6;
    for (int c = 0; c < 3; ++c) {
      const Eigen::Vector3d step = h * Eigen::Vector3d::Unit(c);
      J.col(c) = (residuals(w + step) - residuals(w - step)) / (2.0 * h);
    }
    return J;
  };
  Eigen::Vector3d w = Eigen::Vector3d::Zero();
  sigma_rad = 0.0;
  if (A.empty()) return Eigen::Matrix3d::Identity();
  Eigen::VectorXd r = residuals(w);
  double lambda = 1e-3;
  for (int iteration = 0; iteration < 50; ++iteration) {
    const Eigen::MatrixXd J = jacobian(w);
    const Eigen::Matrix3d JtJ = J.transpose() * J;
    const double scale = std::max(JtJ.diagonal().maxCoeff(), 1e-12);
    const Eigen::Vector3d delta =
        -(JtJ + lambda * scale * Eigen::Matrix3d::Identity()).ldlt().solve(J.transpose() * r);
    const Eigen::VectorXd r_new = residuals(w + delta);
    if (r_new.squaredNorm() < r.squaredNorm()) {
      w += delta;
      r = r_new;
      lambda = std::max(lambda * 0.3, 1e-9);
      if (delta.norm() < 1e-10) break;
    } else if ((lambda *= 10.0) > 1e6) {
      break;
    }
  }
  const Eigen::MatrixXd J = jacobian(w);
  const double smallest = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(J.transpose() * J).eigenvalues()(0);
  const double dof = std::max(1.0, double(r.size()) - 3.0);
  sigma_rad = smallest > 0.0 ? std::sqrt(r.squaredNorm() / dof / smallest) : std::numeric_limits<double>::infinity();
  return so3::exp(w);
}

nlohmann::json statsJson(const ErrorStats& s) {
  return {{"rmse", s.rmse}, {"mean", s.mean}, {"median", s.median}, {"std", s.std}, {"min", s.min}, {"max", s.max}};
}

}  // namespace

ErrorStats ErrorStats::of(const std::vector<double>& errors) {
  ErrorStats s;
  if (errors.empty()) return s;
  const double n = static_cast<double>(errors.size());
  double sum = 0.0, sum_sq = 0.0;
  for (double e : errors) {
    sum += e;
    sum_sq += e * e;
  }
  s.rmse = std::sqrt(sum_sq / n);  // sqrt(dot(e, e) / n)
  s.mean = sum / n;
  s.median = tum::median(errors);
  double var = 0.0;  // numpy.std: population standard deviation, two-pass
  for (double e : errors) var += (e - s.mean) * (e - s.mean);
  s.std = std::sqrt(var / n);
  s.min = *std::min_element(errors.begin(), errors.end());
  s.max = *std::max_element(errors.begin(), errors.end());
  return s;
}

AteResult computeAte(const Trajectory& gt_input, const Trajectory& est_input, const AteOptions& options) {
  requireFinite(options.offset, "offset");
  requireFinite(options.max_difference, "max_difference");
  requireFinite(options.scale, "scale");
  const Trajectory gt = asTumDict(gt_input, "ground-truth");
  const Trajectory est = asTumDict(est_input, "estimated");
  const std::vector<double> gt_stamps = stampsOf(gt), est_stamps = stampsOf(est);

  // matches = associate(first_list=gt, second_list=est, offset, max_difference)
  const auto matches = tum::associate(gt_stamps, est_stamps, options.offset, options.max_difference);
  if (matches.size() < 3)
    fail("ATE: only {} of {} ground-truth and {} estimated stamps associate within {} s (offset {} s); "
         "need at least 3 -- are these the right files?",
         matches.size(), gt.size(), est.size(), options.max_difference, options.offset);

  std::vector<Eigen::Vector3d> first_xyz, second_xyz;
  first_xyz.reserve(matches.size());
  second_xyz.reserve(matches.size());
  for (const auto& [a, b] : matches) {
    first_xyz.push_back(gt[a].T_world_cam.translation());
    second_xyz.push_back(est[b].T_world_cam.translation() * options.scale);
  }
  // rot, trans, trans_error = align(second_xyz, first_xyz)
  const tum::RigidAlignment alignment = tum::alignHorn(second_xyz, first_xyz);

  AteResult result;
  result.pairs = matches.size();
  result.errors = alignment.errors;
  result.error = ErrorStats::of(result.errors);
  result.T_gt_est = Eigen::Isometry3d::Identity();
  result.T_gt_est.linear() = alignment.rotation;
  result.T_gt_est.translation() = alignment.translation;
  result.stamps.reserve(matches.size());
  result.gt_positions = first_xyz;
  result.est_aligned_positions.reserve(matches.size());
  for (std::size_t k = 0; k < matches.size(); ++k) {
    result.stamps.push_back(gt_stamps[matches[k].first]);
    result.est_aligned_positions.push_back(alignment.rotation * second_xyz[k] + alignment.translation);
  }
  return result;
}

RpeResult computeRpe(const Trajectory& gt_input, const Trajectory& est_input, const RpeOptions& options) {
  requireFinite(options.delta, "delta");
  requireFinite(options.offset, "offset");
  requireFinite(options.scale, "scale");
  const Trajectory traj_gt = asTumDict(gt_input, "ground-truth");
  const Trajectory traj_est = asTumDict(est_input, "estimated");
  if (traj_gt.empty() || traj_est.empty())
    fail("RPE: the {} trajectory is empty", traj_gt.empty() ? "ground-truth" : "estimated");
  const std::vector<double> stamps_gt = stampsOf(traj_gt), stamps_est = stampsOf(traj_est);
  const double offset = options.offset;

  // The script's overlap check: distinct estimate stamps reachable through a round trip via ground truth.
  std::set<double> stamps_est_return;
  for (double t_est : stamps_est) {
    const double t_gt = stamps_gt[tum::findClosestIndex(stamps_gt, t_est + offset)];
    stamps_est_return.insert(stamps_est[tum::findClosestIndex(stamps_est, t_gt - offset)]);
  }
  if (stamps_est_return.size() < 2)
    fail("RPE: number of overlap in the timestamps is too small ({} ground-truth, {} estimated poses)",
         traj_gt.size(), traj_est.size());

  std::vector<double> index_est;
  if (options.unit == DeltaUnit::Seconds) {
    index_est = stamps_est;
  } else {
    index_est.resize(traj_est.size());
    for (std::size_t i = 0; i < index_est.size(); ++i) index_est[i] = static_cast<double>(i);
  }

  // --fixed_delta pairs; all of them (the script's random subsampling to max_pairs is not applied).
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  for (std::size_t i = 0; i < traj_est.size(); ++i) {
    const std::size_t j = tum::findClosestIndex(index_est, index_est[i] + options.delta);
    if (j != traj_est.size() - 1) pairs.emplace_back(i, j);
  }

  std::vector<double> gt_intervals;
  for (std::size_t k = 1; k < stamps_gt.size(); ++k) gt_intervals.push_back(stamps_gt[k] - stamps_gt[k - 1]);
  // numpy.median of an empty list is NaN, and comparisons with NaN never skip: mirrored.
  const double gt_max_time_difference = 2.0 * tum::median(gt_intervals);

  std::vector<Eigen::Matrix4d> est_matrices, gt_matrices;
  for (const StampedPose& p : traj_est) est_matrices.push_back(matrixOf(p.T_world_cam));
  for (const StampedPose& p : traj_gt) gt_matrices.push_back(matrixOf(p.T_world_cam));

  RpeResult result;
  std::vector<double> rot_errors_rad;
  std::vector<Eigen::Matrix3d> gt_rotations, est_rotations;  // each pair's relative rotations
  for (const auto& [i, j] : pairs) {
    const double stamp_est_0 = stamps_est[i];
    const double stamp_est_1 = stamps_est[j];
    const std::size_t g0 = tum::findClosestIndex(stamps_gt, stamp_est_0 + offset);
    const std::size_t g1 = tum::findClosestIndex(stamps_gt, stamp_est_1 + offset);
    if (std::abs(stamps_gt[g0] - (stamp_est_0 + offset)) > gt_max_time_difference ||
        std::abs(stamps_gt[g1] - (stamp_est_1 + offset)) > gt_max_time_difference)
      continue;
    const Eigen::Matrix4d est_motion = ominus(est_matrices[j], est_matrices[i]);
    const Eigen::Matrix4d gt_motion = ominus(gt_matrices[g1], gt_matrices[g0]);
    const Eigen::Matrix4d error44 = ominus(scaleTranslation(est_motion, options.scale), gt_motion);
    const double rot = computeAngle(error44);
    gt_rotations.push_back(gt_motion.block<3, 3>(0, 0));
    est_rotations.push_back(est_motion.block<3, 3>(0, 0));
    result.stamps.push_back(stamp_est_0);
    result.trans_errors.push_back(error44.block<3, 1>(0, 3).norm());
    rot_errors_rad.push_back(rot);
    result.rot_errors_deg.push_back(rot * kRadToDeg);
  }
  if (result.stamps.size() < 2)
    fail("RPE: couldn't find matching timestamp pairs between ground-truth and estimated trajectory "
         "({} candidate pairs, {} within {} s of ground truth)",
         pairs.size(), result.stamps.size(), gt_max_time_difference);

  result.pairs = result.stamps.size();
  result.trans = ErrorStats::of(result.trans_errors);
  // The script reports statistics of the radians, each multiplied by 180 / pi.
  const ErrorStats rad = ErrorStats::of(rot_errors_rad);
  result.rot_deg = {rad.rmse * kRadToDeg, rad.mean * kRadToDeg, rad.median * kRadToDeg,
                    rad.std * kRadToDeg,  rad.min * kRadToDeg,  rad.max * kRadToDeg};

  double sigma_rad = 0.0;
  const Eigen::Matrix3d X = cameraFrameRotation(gt_rotations, est_rotations, sigma_rad);
  result.R_gtcam_estcam = X;
  result.camera_offset_deg = so3::angle(X) * kRadToDeg;
  result.camera_offset_sigma_deg = sigma_rad * kRadToDeg;
  std::vector<double> aligned_deg;
  for (std::size_t k = 0; k < gt_rotations.size(); ++k)
    aligned_deg.push_back(so3::angle(gt_rotations[k].transpose() * X * est_rotations[k] * X.transpose()) * kRadToDeg);
  result.rot_deg_camera_aligned = ErrorStats::of(aligned_deg);
  return result;
}

nlohmann::json toJson(const AteResult& ate, const RpeResult& rpe) {
  nlohmann::json ate_json = statsJson(ate.error);
  ate_json["pairs"] = ate.pairs;
  const Eigen::Vector3d offset_deg = so3::log(rpe.R_gtcam_estcam) * kRadToDeg;
  return {{"ate", ate_json},
          {"rpe",
           {{"pairs", rpe.pairs},
            {"trans", statsJson(rpe.trans)},
            {"rot_deg", statsJson(rpe.rot_deg)},
            {"camera_aligned",
             {{"note", "diagnostic, not in the TUM scripts: rot_deg of the same pairs after the fixed rotation of "
                       "the estimate's camera frame that best maps its relative rotations onto the ground truth's "
                       "(offset_deg; offset_rotvec_deg in the estimate's camera axes x right, y down, z forward; "
                       "offset_sigma_deg: its largest standard deviation: where the errors hardly depend on it, the "
                       "offset is a guess and only rot_deg is meaningful)"},
              {"offset_deg", rpe.camera_offset_deg},
              {"offset_sigma_deg", rpe.camera_offset_sigma_deg},
              {"offset_rotvec_deg", {offset_deg.x(), offset_deg.y(), offset_deg.z()}},
              {"rot_deg", statsJson(rpe.rot_deg_camera_aligned)}}}}}};
}

std::string formatReport(const AteResult& ate, const RpeResult& rpe) {
  std::string out;
  out += "ATE (TUM evaluate_ate.py: Horn rigid alignment, no scale)\n";
  out += fmt::format("  ate.pairs          {}\n", ate.pairs);
  const auto metres = [&out](const char* key, double value) { out += fmt::format("  {:<18} {:.9f} m\n", key, value); };
  const auto degrees = [&out](const char* key, double value) {
    out += fmt::format("  {:<18} {:.9f} deg\n", key, value);
  };
  metres("ate.rmse", ate.error.rmse);
  metres("ate.mean", ate.error.mean);
  metres("ate.median", ate.error.median);
  metres("ate.std", ate.error.std);
  metres("ate.min", ate.error.min);
  metres("ate.max", ate.error.max);
  out += "RPE (TUM evaluate_rpe.py --fixed_delta, all pairs)\n";
  out += fmt::format("  rpe.pairs          {}\n", rpe.pairs);
  metres("rpe.trans.rmse", rpe.trans.rmse);
  metres("rpe.trans.mean", rpe.trans.mean);
  metres("rpe.trans.median", rpe.trans.median);
  metres("rpe.trans.std", rpe.trans.std);
  metres("rpe.trans.min", rpe.trans.min);
  metres("rpe.trans.max", rpe.trans.max);
  degrees("rpe.rot_deg.rmse", rpe.rot_deg.rmse);
  degrees("rpe.rot_deg.mean", rpe.rot_deg.mean);
  degrees("rpe.rot_deg.median", rpe.rot_deg.median);
  degrees("rpe.rot_deg.std", rpe.rot_deg.std);
  degrees("rpe.rot_deg.min", rpe.rot_deg.min);
  degrees("rpe.rot_deg.max", rpe.rot_deg.max);
  out += "RPE rotation with the camera frames aligned (diagnostic, not in the TUM scripts)\n";
  out += fmt::format("  {:<18} {:.9f} deg (+- {:.3f})\n", "camera_offset", rpe.camera_offset_deg,
                     rpe.camera_offset_sigma_deg);
  degrees("rpe.rot_aligned", rpe.rot_deg_camera_aligned.rmse);
  return out;
}

}  // namespace rgbdslam
