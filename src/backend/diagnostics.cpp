#include "rgbdslam/backend/diagnostics.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <limits>

#include "rgbdslam/core/se3.h"

namespace rgbdslam {
namespace {
constexpr double kDeg = M_PI / 180.0;
}

std::pair<double, double> largestSigmas(const Matrix6d& information) {
  constexpr double inf = std::numeric_limits<double>::infinity();
  const Eigen::LDLT<Matrix6d> ldlt(information);
  if (!information.allFinite() || ldlt.info() != Eigen::Success || !ldlt.isPositive()) return {inf, inf};
  const Matrix6d cov = ldlt.solve(Matrix6d::Identity());
  if (!cov.allFinite()) return {inf, inf};
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> t(cov.topLeftCorner<3, 3>()), r(cov.bottomRightCorner<3, 3>());
  return {std::sqrt(std::max(0.0, t.eigenvalues().maxCoeff())),
          std::sqrt(std::max(0.0, r.eigenvalues().maxCoeff())) / kDeg};
}

std::pair<double, double> relativePoseError(const Eigen::Isometry3d& T_a_b, const Eigen::Isometry3d& T_truth_a_b) {
  const Eigen::Isometry3d d = T_a_b.inverse() * T_truth_a_b;
  return {d.translation().norm(), so3::angle(d.linear()) / kDeg};
}

std::vector<EdgeGroundTruthCheck> checkEdgesAgainstTruth(
    const PoseGraph& graph, const std::vector<std::optional<Eigen::Isometry3d>>& truth) {
  PoseGraph gt;
  gt.T_world_node.resize(graph.T_world_node.size(), Eigen::Isometry3d::Identity());
  for (std::size_t i = 0; i < truth.size() && i < gt.T_world_node.size(); ++i)
    if (truth[i]) gt.T_world_node[i] = *truth[i];
  std::vector<EdgeGroundTruthCheck> out;
  for (const PoseGraphEdge& e : graph.edges) {
    EdgeGroundTruthCheck c;
    c.from = e.from, c.to = e.to, c.kind = e.kind, c.active = e.active;
    std::tie(c.sigma_translation, c.sigma_rotation_deg) = largestSigmas(e.information);
    c.chi2_estimate = edgeChi2(graph, e);
    c.known = std::size_t(e.from) < truth.size() && std::size_t(e.to) < truth.size() && truth[e.from] && truth[e.to];
    if (c.known) {
      c.chi2_truth = edgeChi2(gt, e);
      std::tie(c.error_translation, c.error_rotation_deg) =
          relativePoseError(e.T_from_to, truth[e.from]->inverse() * *truth[e.to]);
    }
    out.push_back(c);
  }
  return out;
}

std::vector<std::optional<Eigen::Isometry3d>> nodeTruth(const Trajectory& ground_truth,
                                                        const std::vector<double>& node_timestamps) {
  std::vector<std::optional<Eigen::Isometry3d>> out;
  for (double t : node_timestamps) {
    Eigen::Isometry3d T;
    if (interpolatePose(ground_truth, t, T, 0.1)) out.emplace_back(T);
    else out.emplace_back(std::nullopt);
  }
  return out;
}

nlohmann::json toJson(const std::vector<EdgeGroundTruthCheck>& checks) {
  nlohmann::json edges = nlohmann::json::array();
  nlohmann::json summary = nlohmann::json::object();
  for (const EdgeKind kind : {EdgeKind::Sequential, EdgeKind::Loop}) {
    std::vector<double> chi2;
    double err_t = 0, err_r = 0;
    for (const auto& c : checks)
      if (c.kind == kind && c.known && c.active) {
        chi2.push_back(c.chi2_truth);
        err_t += c.error_translation, err_r += c.error_rotation_deg;
      }
    const char* name = kind == EdgeKind::Sequential ? "sequential" : "loop";
    if (chi2.empty()) {
      summary[name] = {{"count", 0}};
      continue;
    }
    std::vector<double> sorted = chi2;
    std::sort(sorted.begin(), sorted.end());
    double sum = 0;
    std::size_t q95 = 0, q999 = 0;
    for (double v : chi2) sum += v, q95 += v <= kChi2Dof6Q95, q999 += v <= kChi2Dof6Q999;
    summary[name] = {{"count", chi2.size()},
                     {"mean_chi2_truth", sum / chi2.size()},
                     {"median_chi2_truth", sorted[sorted.size() / 2]},
                     {"max_chi2_truth", sorted.back()},
                     {"fraction_below_q95", double(q95) / chi2.size()},
                     {"fraction_below_q999", double(q999) / chi2.size()},
                     {"mean_error_translation", err_t / chi2.size()},
                     {"mean_error_rotation_deg", err_r / chi2.size()}};
  }
  summary["note"] = "active edges with ground truth at both nodes; chi2 of the measurement's error against the "
                    "truth under the edge's claimed information (honest: mean ~6, 95 % below 12.59)";
  for (const auto& c : checks) {
    nlohmann::json j = {{"from", c.from}, {"to", c.to},
                        {"kind", c.kind == EdgeKind::Sequential ? "sequential" : "loop"},
                        {"active", c.active}, {"chi2_estimate", c.chi2_estimate},
                        {"sigma_translation", c.sigma_translation}, {"sigma_rotation_deg", c.sigma_rotation_deg}};
    if (c.known) {
      j["chi2_truth"] = c.chi2_truth;
      j["error_translation"] = c.error_translation;
      j["error_rotation_deg"] = c.error_rotation_deg;
    }
    edges.push_back(j);
  }
  return {{"summary", summary}, {"list", edges}};
}

}  // namespace rgbdslam
