#pragma once
// A ring of poses with noisy odometry edges and loop edges, for the pose-graph tests and the benchmark.
#include <random>

#include "rgbdslam/backend/pose_graph.h"
#include "rgbdslam/core/se3.h"

namespace rgbdslam::test {

struct RingGraph {
  PoseGraph graph;                             ///< initialised by chaining the noisy odometry
  std::vector<Eigen::Isometry3d> T_world_true;
};

/// n nodes on a circle of radius 2 m, odometry edges with noise sigma_t / sigma_r (the information matches),
/// and a loop edge (exact, sigma 1 mm / 0.05 deg) from node 0 to every `loop_every`-th node of the last quarter.
inline RingGraph makeRing(int n, double sigma_t, double sigma_r, std::uint32_t seed, int loop_every = 5) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  RingGraph ring;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(2 * std::sin(a), 2 - 2 * std::cos(a), 0.1 * std::sin(3 * a));
    ring.T_world_true.push_back(T);
  }
  auto info = [](double st, double sr) {
    Matrix6d I = Matrix6d::Zero();
    I.diagonal() << Eigen::Vector3d::Constant(1 / (st * st)), Eigen::Vector3d::Constant(1 / (sr * sr));
    return I;
  };
  ring.graph.T_world_node.push_back(ring.T_world_true[0]);
  for (int i = 0; i + 1 < n; ++i) {
    Vector6d noise;
    for (int k = 0; k < 6; ++k) noise[k] = g(rng) * (k < 3 ? sigma_t : sigma_r);
    PoseGraphEdge e;
    e.from = i;
    e.to = i + 1;
    e.T_from_to = ring.T_world_true[i].inverse() * ring.T_world_true[i + 1] * se3::exp(noise);
    e.information = info(sigma_t, sigma_r);
    ring.graph.edges.push_back(e);
    ring.graph.T_world_node.push_back(ring.graph.T_world_node.back() * e.T_from_to);
  }
  for (int j = (3 * n) / 4; j < n; j += loop_every) {
    PoseGraphEdge e;
    e.from = 0;
    e.to = j;
    e.kind = EdgeKind::Loop;
    e.T_from_to = ring.T_world_true[0].inverse() * ring.T_world_true[j];
    e.information = info(0.001, 0.05 * M_PI / 180);
    ring.graph.edges.push_back(e);
  }
  return ring;
}

inline double meanPositionError(const PoseGraph& g, const std::vector<Eigen::Isometry3d>& truth) {
  double s = 0;
  for (std::size_t i = 0; i < truth.size(); ++i) s += (g.T_world_node[i].translation() - truth[i].translation()).norm();
  return s / truth.size();
}

}  // namespace rgbdslam::test
