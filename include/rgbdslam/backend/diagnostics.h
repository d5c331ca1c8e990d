#pragma once
// Ground-truth checks of the pose graph (issue 17): for every edge, the error of its measured relative pose
// against the ground-truth relative pose of its two nodes and the chi2 of that error under the edge's own claimed
// information. An honest edge has chi2 ~ chi2(6) (mean 6, 95 % below 12.59, 99.9 % below 22.46); a mean far below
// 6 means a pessimistic covariance, far above an over-confident one, single large values wrong measurements.
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <optional>
#include <vector>

#include "rgbdslam/backend/pose_graph.h"
#include "rgbdslam/io/trajectory.h"

namespace rgbdslam {

constexpr double kChi2Dof6Q95 = 12.592;   ///< 95 % quantile of chi2 with 6 degrees of freedom
constexpr double kChi2Dof6Q999 = 22.458;  ///< 99.9 % quantile
/// A loop measurement within these of the truth is "good" (what verification should accept).
constexpr double kLoopTruthTranslation = 0.02;
constexpr double kLoopTruthRotationDeg = 1.0;

struct EdgeGroundTruthCheck {
  int from = 0, to = 0;
  EdgeKind kind = EdgeKind::Sequential;
  bool active = true;
  bool known = false;           ///< both nodes have a ground-truth pose
  double error_translation = 0;  ///< |t| of the measurement's error against the ground truth (m)
  double error_rotation_deg = 0;
  double chi2_truth = 0;      ///< e_gt^T I e_gt: the claimed information against the truth
  double chi2_estimate = 0;   ///< e^T I e at the graph's (optimised) poses
  double sigma_translation = 0, sigma_rotation_deg = 0;  ///< largest claimed standard deviations
};

/// Largest standard deviations (translation m, rotation deg) of information^-1; infinite when singular.
std::pair<double, double> largestSigmas(const Matrix6d& information);

/// One check per edge of `graph`; T_world_node_truth[i] is node i's ground-truth pose (nullopt: unknown).
std::vector<EdgeGroundTruthCheck> checkEdgesAgainstTruth(
    const PoseGraph& graph, const std::vector<std::optional<Eigen::Isometry3d>>& T_world_node_truth);

/// The measurement error of a relative pose T_a_b against the truth: (translation m, rotation deg) of
/// T_a_b^-1 * T_truth_a_b.
std::pair<double, double> relativePoseError(const Eigen::Isometry3d& T_a_b, const Eigen::Isometry3d& T_truth_a_b);

/// Ground-truth poses of the nodes: the truth interpolated at each node's (sub-map's first frame's) timestamp.
std::vector<std::optional<Eigen::Isometry3d>> nodeTruth(const Trajectory& ground_truth,
                                                        const std::vector<double>& node_timestamps);

/// {"edges": [...], "summary": {"sequential": {...}, "loop": {...}}}: per kind count, mean / median / max chi2
/// against the truth, the fraction below the 95 % and 99.9 % quantiles, mean error.
nlohmann::json toJson(const std::vector<EdgeGroundTruthCheck>& checks);

}  // namespace rgbdslam
