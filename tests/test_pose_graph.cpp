// Pose graph: the edge error's convention, the information conversion, Ceres optimisation (gauge, accuracy,
// robustness to a false loop), the g2o round trip and bad input.
#include <gtest/gtest.h>

#include <fstream>

#include "pose_graph_fixture.h"
#include "rgbdslam/backend/pose_graph.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"
#include "test_util.h"

using namespace rgbdslam;

namespace {

Eigen::Isometry3d randomPose(std::mt19937& rng, double t_scale = 1.0, double r_scale = 1.0) {
  std::normal_distribution<double> g(0.0, 1.0);
  Vector6d xi;
  for (int k = 0; k < 6; ++k) xi[k] = g(rng) * (k < 3 ? t_scale : r_scale);
  return se3::exp(xi);
}

Matrix6d randomInformation(std::mt19937& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Matrix6d A;
  for (int i = 0; i < 36; ++i) A.data()[i] = g(rng);
  return A * A.transpose() + 6 * Matrix6d::Identity();
}

}  // namespace

TEST(PoseGraph, EdgeErrorIsTheRightPerturbationTwistToFirstOrder) {
  std::mt19937 rng(1);
  PoseGraph g;
  g.T_world_node = {randomPose(rng), randomPose(rng)};
  PoseGraphEdge e;
  e.T_from_to = g.T_world_node[0].inverse() * g.T_world_node[1];
  e.to = 1;
  EXPECT_LT(edgeError(g, e).norm(), 1e-12);  // exact measurement: zero error
  for (int trial = 0; trial < 10; ++trial) {
    const Vector6d d = (Vector6d() << 1e-4, -2e-4, 3e-4, 2e-4, -1e-4, 1.5e-4).finished() * (trial + 1);
    PoseGraph p = g;
    p.T_world_node[1] = g.T_world_node[1] * se3::exp(d);  // T_ab = T_meas exp(d): e = d + O(|d|^2)
    EXPECT_LT((edgeError(p, e) - d).norm(), 10 * d.squaredNorm()) << trial;
  }
}

TEST(PoseGraph, LeftToRightInformationMatchesTheAdjoint) {
  std::mt19937 rng(2);
  const Eigen::Isometry3d T = randomPose(rng);
  const Matrix6d I_left = randomInformation(rng);
  const Matrix6d I_right = leftToRightInformation(T, I_left);
  // exp(d_left) T == T exp(d_right) with d_left = Ad_T d_right: the quadratic forms agree.
  for (int k = 0; k < 5; ++k) {
    Vector6d d_right;
    for (int i = 0; i < 6; ++i) d_right[i] = std::normal_distribution<double>(0, 1e-3)(rng);
    const Vector6d d_left = se3::log(T * se3::exp(d_right) * T.inverse());
    EXPECT_NEAR(d_left.dot(I_left * d_left), d_right.dot(I_right * d_right), 1e-9 * (1 + d_left.dot(I_left * d_left)));
  }
}

TEST(PoseGraph, OptimisationReducesDriftAndKeepsTheFirstNode) {
  test::RingGraph ring = test::makeRing(60, 0.01, 0.01, 7);
  const double before = test::meanPositionError(ring.graph, ring.T_world_true);
  const Eigen::Isometry3d first = ring.graph.T_world_node[0];
  auto last_error = [&] { return (ring.graph.T_world_node.back().translation() - ring.T_world_true.back().translation()).norm(); };
  const double last_before = last_error();
  const PoseGraphReport r = optimizePoseGraph(ring.graph);
  const double after = test::meanPositionError(ring.graph, ring.T_world_true);
  EXPECT_TRUE(r.converged);
  EXPECT_LT(r.final_cost, r.initial_cost);
  EXPECT_TRUE(r.deactivated.empty());
  // The middle of the ring keeps a random-walk bridge of error; the loop's end is pinned.
  EXPECT_LT(after, 0.6 * before) << "before " << before << " after " << after;
  EXPECT_LT(last_error(), 0.1 * last_before) << last_before;
  EXPECT_TRUE(ring.graph.T_world_node[0].isApprox(first, 1e-15));
  for (const auto& T : ring.graph.T_world_node) EXPECT_TRUE(se3::isValid(T));
}

TEST(PoseGraph, ExactMeasurementsAreAFixedPoint) {
  test::RingGraph ring = test::makeRing(20, 1e-9, 1e-9, 3);
  ring.graph.T_world_node = ring.T_world_true;
  for (auto& e : ring.graph.edges) e.T_from_to = ring.T_world_true[e.from].inverse() * ring.T_world_true[e.to];
  optimizePoseGraph(ring.graph);
  EXPECT_LT(test::meanPositionError(ring.graph, ring.T_world_true), 1e-9);
}

TEST(PoseGraph, FalseLoopIsDeactivatedAndDoesNotWreckTheMap) {
  test::RingGraph ring = test::makeRing(60, 0.01, 0.01, 11);
  test::RingGraph clean = ring;
  optimizePoseGraph(clean.graph);
  const double clean_error = test::meanPositionError(clean.graph, ring.T_world_true);
  // A confident loop claiming node 30 (the far side of the ring, 4 m away) sits 0.5 m from node 10.
  PoseGraphEdge wrong;
  wrong.from = 10;
  wrong.to = 30;
  wrong.kind = EdgeKind::Loop;
  wrong.T_from_to = Eigen::Isometry3d::Identity();
  wrong.T_from_to.translation() = Eigen::Vector3d(0.5, 0, 0);
  wrong.information = ring.graph.edges.back().information;
  ring.graph.edges.push_back(wrong);
  const PoseGraphReport r = optimizePoseGraph(ring.graph);
  ASSERT_EQ(r.deactivated.size(), 1u);
  EXPECT_EQ(r.deactivated[0], ring.graph.edges.size() - 1);
  EXPECT_FALSE(ring.graph.edges.back().active);
  EXPECT_NEAR(test::meanPositionError(ring.graph, ring.T_world_true), clean_error, 0.1 * clean_error + 1e-4);

  // Without outlier rejection the Cauchy loss alone keeps the wrong loop from pulling the graph together.
  test::RingGraph robust_only = ring;
  for (auto& e : robust_only.graph.edges) e.active = true;
  robust_only.graph.T_world_node = test::makeRing(60, 0.01, 0.01, 11).graph.T_world_node;
  PoseGraphOptimizerOptions o;
  o.outlier_chi2 = 0;
  optimizePoseGraph(robust_only.graph, o);
  EXPECT_LT(test::meanPositionError(robust_only.graph, ring.T_world_true), 2 * clean_error + 0.01);
  // ... which plain least squares does not.
  test::RingGraph plain = robust_only;
  plain.graph.T_world_node = test::makeRing(60, 0.01, 0.01, 11).graph.T_world_node;
  o.loop_loss = "none";
  optimizePoseGraph(plain.graph, o);
  EXPECT_GT(test::meanPositionError(plain.graph, ring.T_world_true),
            test::meanPositionError(robust_only.graph, ring.T_world_true) + 0.1);
}

TEST(PoseGraph, G2oRoundTrip) {
  test::RingGraph ring = test::makeRing(25, 0.01, 0.01, 5);
  std::mt19937 rng(9);
  for (auto& e : ring.graph.edges) e.information = randomInformation(rng);
  ring.graph.edges[3].active = false;
  const auto dir = test::tempDir();
  const std::string path = (dir / "graph.g2o").string();
  writeG2o(path, ring.graph);
  const PoseGraph back = readG2o(path);
  ASSERT_EQ(back.T_world_node.size(), ring.graph.T_world_node.size());
  ASSERT_EQ(back.edges.size(), ring.graph.edges.size());
  for (std::size_t i = 0; i < back.T_world_node.size(); ++i)
    EXPECT_TRUE(back.T_world_node[i].isApprox(ring.graph.T_world_node[i], 1e-14)) << i;
  for (std::size_t k = 0; k < back.edges.size(); ++k) {
    const auto& a = ring.graph.edges[k];
    const auto& b = back.edges[k];
    EXPECT_EQ(a.from, b.from);
    EXPECT_EQ(a.to, b.to);
    EXPECT_EQ(a.kind, b.kind) << k;
    EXPECT_EQ(a.active, b.active) << k;
    EXPECT_TRUE(a.T_from_to.isApprox(b.T_from_to, 1e-14)) << k;
    EXPECT_LT((a.information - b.information).norm(), 1e-12 * a.information.norm()) << k;
  }
  // The g2o convention: the rotation block of the stored information is 4x ours (e_rot = 2 vec q).
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("EDGE_SE3:QUAT 0 1 ", 0) == 0) break;
  std::istringstream ls(line);
  std::string tag;
  int a, b;
  double v[7], info[21];
  ls >> tag >> a >> b;
  for (double& x : v) ls >> x;
  for (double& x : info) ls >> x;
  EXPECT_NEAR(info[0], ring.graph.edges[0].information(0, 0), 1e-9 * info[0]);
  EXPECT_NEAR(info[15], 4 * ring.graph.edges[0].information(3, 3), 1e-9 * info[15]);  // (3,3) is the 16th entry
}

TEST(PoseGraph, BadInputIsAnError) {
  EXPECT_NE(test::errorOf([] { parseG2o("VERTEX_SE3:QUAT 0 1 2 3 0 0 0\n", "x.g2o"); }).find("x.g2o:1"),
            std::string::npos);
  EXPECT_NE(test::errorOf([] { parseG2o("VERTEX_SE3:QUAT 1 0 0 0 0 0 0 1\n", "x.g2o"); }).find("vertex 0"),
            std::string::npos);
  EXPECT_NE(test::errorOf([] { parseG2o("VERTEX_XY 0 1 2\n", "x.g2o"); }).find("unsupported"), std::string::npos);
  EXPECT_NE(test::errorOf([] { readG2o("/nonexistent/graph.g2o"); }).find("/nonexistent/graph.g2o"),
            std::string::npos);
  PoseGraph g;
  g.T_world_node.resize(2, Eigen::Isometry3d::Identity());
  PoseGraphEdge e;
  e.to = 1;
  e.information = -Matrix6d::Identity();
  g.edges.push_back(e);
  EXPECT_NE(test::errorOf([&] { optimizePoseGraph(g); }).find("positive definite"), std::string::npos);
  g.edges[0].information = Matrix6d::Identity();
  g.edges[0].to = 5;
  EXPECT_NE(test::errorOf([&] { optimizePoseGraph(g); }).find("invalid"), std::string::npos);
  PoseGraphOptimizerOptions o;
  o.loop_loss = "tukey";
  EXPECT_NE(test::errorOf([&] { validate(o); }).find("tukey"), std::string::npos);
}

// Issue 17, "never worse": with neither a robust loss nor outlier rounds, a wrong loop pulls the graph off; the
// consistency gate sees the odometry edges leave their covariance, drops that loop, re-optimises from the poses before
// the call, and the result equals the optimisation without the wrong loop. A graph whose only loop is wrong and too
// weak to strain the odometry beyond its covariance cannot worsen it by much.
TEST(PoseGraph, ConsistencyGateRejectsAnOptimisationThatWouldRaiseTheError) {
  test::RingGraph ring = test::makeRing(60, 0.01, 0.01, 11);
  PoseGraphOptimizerOptions plain;
  plain.loop_loss = "none";
  plain.outlier_chi2 = 0;
  test::RingGraph clean = ring;
  const ConsistentOptimisationReport rc = optimizePoseGraphConsistent(clean.graph, plain);
  EXPECT_TRUE(rc.applied);
  EXPECT_TRUE(rc.gate_dropped.empty());
  EXPECT_LT(rc.loop_chi2_after, rc.loop_chi2_before);
  const double clean_error = test::meanPositionError(clean.graph, ring.T_world_true);
  const double chain_error = test::meanPositionError(ring.graph, ring.T_world_true);
  EXPECT_LT(clean_error, 0.5 * chain_error);  // the true loops help and are kept

  PoseGraphEdge wrong;
  wrong.from = 10;
  wrong.to = 30;
  wrong.kind = EdgeKind::Loop;
  wrong.T_from_to.translation() = Eigen::Vector3d(0.5, 0, 0);
  wrong.information = ring.graph.edges.back().information;
  test::RingGraph bad = ring;
  bad.graph.edges.push_back(wrong);
  // Plain least squares with the wrong loop: the error rises far above the chain's.
  test::RingGraph ungated = bad;
  optimizePoseGraph(ungated.graph, plain);
  EXPECT_GT(test::meanPositionError(ungated.graph, ring.T_world_true), chain_error + 0.1);
  const ConsistentOptimisationReport r = optimizePoseGraphConsistent(bad.graph, plain);
  ASSERT_EQ(r.gate_dropped.size(), 1u);
  EXPECT_EQ(r.gate_dropped[0], bad.graph.edges.size() - 1);
  EXPECT_FALSE(bad.graph.edges.back().active);
  EXPECT_TRUE(r.applied);
  EXPECT_LE(r.max_sequential_chi2, ConsistencyGateOptions{}.sequential_chi2_max);
  for (std::size_t i = 0; i < ring.T_world_true.size(); ++i)
    EXPECT_LT((bad.graph.T_world_node[i].translation() - clean.graph.T_world_node[i].translation()).norm(), 1e-6)
        << i;

  // Only a wrong loop: every round fails until it is dropped; the poses are the chain's again.
  test::RingGraph only_wrong = ring;
  only_wrong.graph.edges.erase(only_wrong.graph.edges.begin() + 59, only_wrong.graph.edges.end());
  only_wrong.graph.edges.push_back(wrong);
  const auto before = only_wrong.graph.T_world_node;
  const ConsistentOptimisationReport r2 = optimizePoseGraphConsistent(only_wrong.graph, plain);
  EXPECT_EQ(r2.gate_dropped.size(), 1u);
  for (std::size_t i = 0; i < before.size(); ++i)
    EXPECT_LT((only_wrong.graph.T_world_node[i].translation() - before[i].translation()).norm(), 1e-6) << i;

  // With the gate disabled the same call applies the damaging result.
  test::RingGraph off = bad;
  for (auto& e : off.graph.edges) e.active = true;
  off.graph.T_world_node = ring.graph.T_world_node;
  ConsistencyGateOptions disabled;
  disabled.enabled = false;
  EXPECT_TRUE(optimizePoseGraphConsistent(off.graph, plain, disabled).applied);
  EXPECT_GT(test::meanPositionError(off.graph, ring.T_world_true), chain_error + 0.1);
}

namespace {

/// A 40-node ring with little drift, its loops removed, and the sequential edges 12 -> 28 claimed loose (20 cm /
/// 11 deg: the widened edges of unconfirmed recoveries): a loop between 12 and 28 can then bend the chain without
/// straining any sequential edge beyond its covariance.
test::RingGraph looseRing() {
  test::RingGraph ring = test::makeRing(40, 0.002, 0.001, 21);
  ring.graph.edges.resize(39);  // the sequential edges only
  for (int i = 12; i < 28; ++i) {
    Matrix6d loose = Matrix6d::Zero();
    loose.diagonal() << Eigen::Vector3d::Constant(1 / (0.2 * 0.2)), Eigen::Vector3d::Constant(1 / (0.2 * 0.2));
    ring.graph.edges[i].information = loose;
  }
  return ring;
}

PoseGraphEdge loopEdge(const test::RingGraph& ring, int from, int to, double offset_x) {
  PoseGraphEdge e;
  e.from = from;
  e.to = to;
  e.kind = EdgeKind::Loop;
  e.T_from_to = ring.T_world_true[from].inverse() * ring.T_world_true[to];
  e.T_from_to.translation().x() += offset_x;
  e.information.diagonal() << Eigen::Vector3d::Constant(1 / (0.01 * 0.01)),
      Eigen::Vector3d::Constant(1 / std::pow(0.5 * M_PI / 180, 2));
  return e;
}

}  // namespace

// Issue 17 on kf58 played forward and back: with loose sequential edges (most frames recovered) a wrong loop strains
// no odometry edge, and the gate applied it. A loop that confirmed the graph when it was found (kept inactive, so
// that its noise is not added) is a witness: a result that contradicts it beyond the sequential bound is not
// consistent, so the wrong loop is dropped and the chain stays.
TEST(PoseGraph, AConfirmingLoopWitnessesAgainstAWrongOne) {
  PoseGraphOptimizerOptions plain;
  plain.loop_loss = "none";
  plain.outlier_chi2 = 0;
  test::RingGraph ring = looseRing();
  PoseGraphEdge witness = loopEdge(ring, 10, 30, 0.0);  // the truth: it confirms the chain
  witness.active = false;
  witness.witness = true;
  ring.graph.edges.push_back(witness);
  EXPECT_LT(edgeChi2(ring.graph, witness), 12.59);
  ring.graph.edges.push_back(loopEdge(ring, 12, 28, 0.2));  // 20 cm off the truth
  const std::size_t wrong = ring.graph.edges.size() - 1;
  const std::vector<Eigen::Isometry3d> chain = ring.graph.T_world_node;  // the odometry
  const double chain_error = test::meanPositionError(ring.graph, ring.T_world_true);

  test::RingGraph without = ring;  // the same graph, the witness not marked: the gate applies the wrong loop
  without.graph.edges[wrong - 1].witness = false;
  const ConsistentOptimisationReport r0 = optimizePoseGraphConsistent(without.graph, plain);
  EXPECT_TRUE(r0.applied);
  EXPECT_TRUE(r0.gate_dropped.empty());
  EXPECT_GT(test::meanPositionError(without.graph, ring.T_world_true), chain_error + 0.02);

  const ConsistentOptimisationReport r = optimizePoseGraphConsistent(ring.graph, plain);
  ASSERT_EQ(r.gate_dropped.size(), 1u);
  EXPECT_EQ(r.gate_dropped[0], wrong);
  EXPECT_NE(r.reason.find("confirming loop 10 -> 30"), std::string::npos) << r.reason;
  EXPECT_FALSE(ring.graph.edges[wrong].active);
  for (std::size_t i = 0; i < chain.size(); ++i)
    EXPECT_LT((ring.graph.T_world_node[i].translation() - chain[i].translation()).norm(), 1e-9) << i;
}
