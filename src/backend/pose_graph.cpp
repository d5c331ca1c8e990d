#include "rgbdslam/backend/pose_graph.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <memory>
#include <sstream>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/io/file_io.h"

namespace rgbdslam {
namespace {

/// Edge error of the header for a relative pose (p_ab, q_ab) against a measurement, templated for autodiff.
template <class T>
Eigen::Matrix<T, 6, 1> relativeError(const Eigen::Matrix<T, 3, 1>& p_ab, const Eigen::Quaternion<T>& q_ab,
                                     const Eigen::Vector3d& p_meas, const Eigen::Quaterniond& q_meas) {
  const Eigen::Quaternion<T> q_meas_inv = q_meas.conjugate().cast<T>();
  Eigen::Quaternion<T> dq = q_meas_inv * q_ab;
  if (dq.w() < T(0)) dq.coeffs() = -dq.coeffs();  // the same rotation; keeps e continuous at the optimum
  Eigen::Matrix<T, 6, 1> e;
  e.template head<3>() = q_meas_inv * (p_ab - p_meas.cast<T>());
  e.template tail<3>() = T(2) * dq.vec();
  return e;
}

/// Ceres pose_graph_3d's PoseGraph3dErrorTerm with the g2o error, unwhitened: e only (6 residuals).
struct RelativePoseError {
  explicit RelativePoseError(const Eigen::Isometry3d& T_ab)
      : p_meas(T_ab.translation()), q_meas(Eigen::Quaterniond(T_ab.linear()).normalized()) {}

  /// a, b: [p (3), q (4, Eigen order x y z w)] of T_world_a, T_world_b.
  template <class T>
  bool operator()(const T* a, const T* b, T* e_ptr) const {
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> p_a(a), p_b(b);
    const Eigen::Map<const Eigen::Quaternion<T>> q_a(a + 3), q_b(b + 3);
    const Eigen::Quaternion<T> q_a_inv = q_a.conjugate();
    const Eigen::Matrix<T, 3, 1> p_ab = q_a_inv * (p_b - p_a);
    const Eigen::Quaternion<T> q_ab = q_a_inv * q_b;
    Eigen::Map<Eigen::Matrix<T, 6, 1>> e(e_ptr);
    e = relativeError<T>(p_ab, q_ab, p_meas, q_meas);
    return true;
  }

  Eigen::Vector3d p_meas;
  Eigen::Quaterniond q_meas;
};

/// r = L^T e with L L^T = I, so |r|^2 = chi2. The whitening is applied to e and its Jacobians in plain doubles after
/// the automatic differentiation of e (rather than inside it on 14-dimensional jets): the same numbers up to
/// rounding, a quarter less time per solve.
class RelativePoseCost final : public ceres::SizedCostFunction<6, 7, 7> {
 public:
  RelativePoseCost(const Eigen::Isometry3d& T_ab, const Matrix6d& sqrt_information)
      : error_(new RelativePoseError(T_ab)), sqrt_information_(sqrt_information) {}

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    Eigen::Matrix<double, 6, 1> e;
    if (!error_.Evaluate(parameters, e.data(), jacobians)) return false;
    Eigen::Map<Eigen::Matrix<double, 6, 1>> r(residuals);
    r = sqrt_information_ * e;
    if (jacobians)
      for (int k = 0; k < 2; ++k)
        if (jacobians[k]) {
          Eigen::Map<Eigen::Matrix<double, 6, 7, Eigen::RowMajor>> J(jacobians[k]);
          J = (sqrt_information_ * J).eval();
        }
    return true;
  }

  static ceres::CostFunction* create(const Eigen::Isometry3d& T_ab, const Matrix6d& sqrt_information) {
    return new RelativePoseCost(T_ab, sqrt_information);
  }

 private:
  ceres::AutoDiffCostFunction<RelativePoseError, 6, 7, 7> error_;
  Matrix6d sqrt_information_;
};

/// L^T with L L^T = I (upper triangular), or Error naming the edge when I is not finite, symmetric PD.
Matrix6d sqrtInformation(const Matrix6d& information, std::size_t edge_index) {
  if (!information.allFinite()) fail("pose graph edge {}: information matrix is not finite", edge_index);
  const double scale = std::max(1.0, information.cwiseAbs().maxCoeff());
  if ((information - information.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale)
    fail("pose graph edge {}: information matrix is not symmetric", edge_index);
  const Eigen::LLT<Matrix6d> llt(0.5 * (information + information.transpose()));
  if (llt.info() != Eigen::Success) fail("pose graph edge {}: information matrix is not positive definite", edge_index);
  return llt.matrixL().transpose();
}

ceres::LossFunction* makeLoss(const std::string& name, double scale) {
  if (name == "none") return nullptr;
  if (name == "huber") return new ceres::HuberLoss(scale);
  return new ceres::CauchyLoss(scale);
}

/// One parameter block per node: translation and unit quaternion (Eigen order x, y, z, w) on the product manifold
/// R^3 x S^3, so that Ceres handles one block per node.
using NodeParameters = std::array<double, 7>;
using PoseManifold = ceres::ProductManifold<ceres::EuclideanManifold<3>, ceres::EigenQuaternionManifold>;

/// One Ceres solve over the active edges; poses written back.
ceres::Solver::Summary solveOnce(PoseGraph& graph, const PoseGraphOptimizerOptions& options) {
  std::vector<NodeParameters> nodes(graph.T_world_node.size());
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    const Eigen::Isometry3d& T = graph.T_world_node[i];
    Eigen::Map<Eigen::Vector3d>(nodes[i].data()) = T.translation();
    Eigen::Map<Eigen::Quaterniond>(nodes[i].data() + 3) = Eigen::Quaterniond(T.linear()).normalized();
  }
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  std::vector<bool> used(nodes.size(), false);
  for (std::size_t k = 0; k < graph.edges.size(); ++k) {
    const PoseGraphEdge& e = graph.edges[k];
    if (!e.active) continue;
    ceres::LossFunction* loss =
        e.kind == EdgeKind::Loop ? makeLoss(options.loop_loss, options.loop_loss_scale) : nullptr;
    NodeParameters& a = nodes[e.from];
    NodeParameters& b = nodes[e.to];
    problem.AddResidualBlock(RelativePoseCost::create(e.T_from_to, sqrtInformation(e.information, k)), loss,
                             a.data(), b.data());
    used[e.from] = used[e.to] = true;
  }
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    if (!used[i]) continue;
    problem.SetManifold(nodes[i].data(), new PoseManifold);
  }
  ceres::Solver::Summary summary;
  if (!used[0] && problem.NumResidualBlocks() > 0) {
    // Node 0 is in no active edge: the gauge is then fixed by the lowest used node instead.
    for (std::size_t i = 0; i < nodes.size(); ++i)
      if (used[i]) {
        problem.SetParameterBlockConstant(nodes[i].data());
        break;
      }
  } else if (used[0]) {
    problem.SetParameterBlockConstant(nodes[0].data());
  }
  if (problem.NumResidualBlocks() == 0) return summary;
  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver.max_num_iterations = options.max_iterations;
  solver.num_threads = options.num_threads;
  solver.logging_type = ceres::SILENT;
  solver.minimizer_progress_to_stdout = false;
  ceres::Solve(solver, &problem, &summary);
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    if (!used[i]) continue;
    const Eigen::Quaterniond q = Eigen::Map<const Eigen::Quaterniond>(nodes[i].data() + 3).normalized();
    const Eigen::Vector3d p = Eigen::Map<const Eigen::Vector3d>(nodes[i].data());
    if (!p.allFinite() || !q.coeffs().allFinite()) continue;  // never write a NaN pose (Ceres rejects such steps)
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = q.toRotationMatrix();
    T.translation() = p;
    graph.T_world_node[i] = T;
  }
  return summary;
}

Matrix6d g2oScale() {
  Matrix6d S = Matrix6d::Identity();
  S.bottomRightCorner<3, 3>() *= 2.0;  // e_rot = 2 vec q: I_g2o = S^T I S with S = diag(1, 1, 1, 2, 2, 2)
  return S;
}

std::string edgeLine(const PoseGraphEdge& e) {
  const Eigen::Quaterniond q = Eigen::Quaterniond(e.T_from_to.linear()).normalized();
  const Eigen::Vector3d& t = e.T_from_to.translation();
  const Matrix6d info = g2oScale().transpose() * e.information * g2oScale();
  std::string line = fmt::format("EDGE_SE3:QUAT {} {} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g}", e.from,
                                 e.to, t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w());
  for (int r = 0; r < 6; ++r)
    for (int c = r; c < 6; ++c) line += fmt::format(" {:.17g}", info(r, c));
  return line;
}

}  // namespace

std::size_t PoseGraph::loopEdges() const {
  std::size_t n = 0;
  for (const auto& e : edges) n += e.kind == EdgeKind::Loop;
  return n;
}

Vector6d edgeError(const PoseGraph& graph, const PoseGraphEdge& edge) {
  const Eigen::Isometry3d T_ab = graph.T_world_node.at(edge.from).inverse() * graph.T_world_node.at(edge.to);
  return relativeError<double>(T_ab.translation(), Eigen::Quaterniond(T_ab.linear()).normalized(),
                               edge.T_from_to.translation(), Eigen::Quaterniond(edge.T_from_to.linear()).normalized());
}

double edgeChi2(const PoseGraph& graph, const PoseGraphEdge& edge) {
  const Vector6d e = edgeError(graph, edge);
  return e.dot(edge.information * e);
}

ConsistentOptimisationReport optimizePoseGraphConsistent(PoseGraph& graph, const PoseGraphOptimizerOptions& options,
                                                         const ConsistencyGateOptions& gate) {
  ConsistentOptimisationReport out;
  const std::vector<Eigen::Isometry3d> before = graph.T_world_node;
  PoseGraph at_before;
  at_before.T_world_node = before;
  for (int round = 0;; ++round) {
    graph.T_world_node = before;
    const PoseGraphReport rep = optimizePoseGraph(graph, options);
    if (round == 0) out.optimisation.initial_cost = rep.initial_cost;
    out.optimisation.final_cost = rep.final_cost;
    out.optimisation.iterations += rep.iterations;
    out.optimisation.rounds += rep.rounds;
    out.optimisation.converged = rep.converged;
    out.optimisation.ms += rep.ms;
    out.optimisation.deactivated.insert(out.optimisation.deactivated.end(), rep.deactivated.begin(),
                                        rep.deactivated.end());
    out.rounds = round + 1;
    double loop_before = 0, loop_after = 0, seq_max = 0, worst_chi2 = -1, witness_max = 0, witness_bound = 0;
    std::size_t worst = graph.edges.size(), active_loops = 0, broken_witness = graph.edges.size();
    for (std::size_t k = 0; k < graph.edges.size(); ++k) {
      const PoseGraphEdge& e = graph.edges[k];
      if (!e.active && e.witness) {
        // A loop that confirmed the graph: the result must not contradict it beyond the odometry's bound.
        const double chi2 = edgeChi2(graph, e);
        witness_max = std::max(witness_max, chi2);
        if (broken_witness == graph.edges.size()) {
          const double bound = std::max(edgeChi2(at_before, e), gate.sequential_chi2_max);
          if (chi2 > bound) broken_witness = k, witness_bound = bound;
        }
      }
      if (!e.active) continue;
      const double chi2 = edgeChi2(graph, e);
      if (e.kind == EdgeKind::Sequential) {
        seq_max = std::max(seq_max, chi2);
      } else {
        ++active_loops;
        loop_after += chi2;
        loop_before += edgeChi2(at_before, e);
        if (chi2 > worst_chi2) worst_chi2 = chi2, worst = k;
      }
    }
    out.loop_chi2_before = loop_before, out.loop_chi2_after = loop_after, out.max_sequential_chi2 = seq_max;
    out.max_witness_chi2 = witness_max;
    const bool finite = std::all_of(graph.T_world_node.begin(), graph.T_world_node.end(),
                                    [](const Eigen::Isometry3d& T) { return T.matrix().allFinite(); });
    std::string why;
    if (!finite) why = "non-finite pose";
    else if (seq_max > gate.sequential_chi2_max)
      why = fmt::format("a sequential edge's chi2 {:.1f} > {:.1f}", seq_max, gate.sequential_chi2_max);
    else if (loop_after > loop_before + gate.loop_chi2_tolerance)
      why = fmt::format("the loops' chi2 rose from {:.2f} to {:.2f}", loop_before, loop_after);
    else if (broken_witness < graph.edges.size()) {
      const PoseGraphEdge& w = graph.edges[broken_witness];
      why = fmt::format("a confirming loop {} -> {} is contradicted (chi2 {:.1f} > {:.1f})", w.from, w.to,
                        edgeChi2(graph, w), witness_bound);
    }
    if (!gate.enabled || why.empty()) {
      out.applied = true;
      return out;
    }
    out.reason = why;
    if (active_loops == 0 || round >= gate.max_rounds) break;
    graph.edges[worst].active = false;  // the loop fighting the odometry most
    out.gate_dropped.push_back(worst);
  }
  // Nothing consistent: the call changes nothing. The poses stay those of before, and so do the loops they were
  // optimised with (a loop dropped here but kept in the poses would leave its pull in a graph that reports it
  // inactive); gate_dropped still lists what was tried.
  graph.T_world_node = before;
  for (const std::size_t k : out.gate_dropped) graph.edges[k].active = true;
  for (const std::size_t k : out.optimisation.deactivated) graph.edges[k].active = true;
  out.applied = false;
  return out;
}

Matrix6d leftToRightInformation(const Eigen::Isometry3d& T, const Matrix6d& information_left) {
  const Matrix6d Ad = se3::adjoint(T);
  const Matrix6d I = Ad.transpose() * information_left * Ad;
  return 0.5 * (I + I.transpose());
}

void validate(const PoseGraphOptimizerOptions& o) {
  if (o.loop_loss != "none" && o.loop_loss != "huber" && o.loop_loss != "cauchy")
    fail("backend.loop_loss: unknown loss '{}' (choose none, huber or cauchy)", o.loop_loss);
  if (!(o.loop_loss_scale > 0)) fail("backend.loop_loss_scale must be > 0 (got {})", o.loop_loss_scale);
  if (!(o.outlier_chi2 >= 0)) fail("backend.outlier_chi2 must be >= 0 (got {})", o.outlier_chi2);
  if (o.max_iterations < 1) fail("pose graph: max_iterations must be >= 1 (got {})", o.max_iterations);
  if (o.max_outlier_rounds < 0) fail("pose graph: max_outlier_rounds must be >= 0 (got {})", o.max_outlier_rounds);
  if (o.num_threads < 1) fail("pose graph: num_threads must be >= 1 (got {})", o.num_threads);
}

PoseGraphReport optimizePoseGraph(PoseGraph& graph, const PoseGraphOptimizerOptions& options) {
  validate(options);
  const Timer timer;
  if (graph.T_world_node.empty()) fail("pose graph: no nodes to optimise");
  for (std::size_t k = 0; k < graph.edges.size(); ++k) {
    const auto& e = graph.edges[k];
    const int n = int(graph.T_world_node.size());
    if (e.from < 0 || e.to < 0 || e.from >= n || e.to >= n || e.from == e.to)
      fail("pose graph edge {}: nodes {} -> {} invalid for a graph of {} nodes", k, e.from, e.to, n);
    if (!se3::isValid(e.T_from_to, 1e-6)) fail("pose graph edge {}: measurement is not a valid rigid transform", k);
  }
  PoseGraphReport report;
  for (int round = 0;; ++round) {
    const ceres::Solver::Summary s = solveOnce(graph, options);
    if (round == 0) report.initial_cost = s.initial_cost;
    report.final_cost = s.final_cost;
    report.iterations += int(s.iterations.size());
    report.converged = s.termination_type == ceres::CONVERGENCE;
    report.rounds = round + 1;
    if (options.outlier_chi2 <= 0 || round >= options.max_outlier_rounds) break;
    // Sect. III-4 accepts loops on the registration alone; the robust loss already limits a wrong loop's pull,
    // and one that still disagrees with the optimised graph by more than outlier_chi2 is dropped.
    std::size_t worst = graph.edges.size();
    double worst_chi2 = options.outlier_chi2;
    for (std::size_t k = 0; k < graph.edges.size(); ++k) {
      const auto& e = graph.edges[k];
      if (!e.active || e.kind != EdgeKind::Loop) continue;
      const double chi2 = edgeChi2(graph, e);
      if (chi2 > worst_chi2) worst_chi2 = chi2, worst = k;
    }
    if (worst == graph.edges.size()) break;
    graph.edges[worst].active = false;  // one at a time: the worst outlier can drag good loops away
    report.deactivated.push_back(worst);
  }
  report.ms = timer.elapsedMs();
  return report;
}

std::string toG2oText(const PoseGraph& graph) {
  std::string out;
  for (std::size_t i = 0; i < graph.T_world_node.size(); ++i) {
    const Eigen::Isometry3d& T = graph.T_world_node[i];
    const Eigen::Quaterniond q = Eigen::Quaterniond(T.linear()).normalized();
    out += fmt::format("VERTEX_SE3:QUAT {} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g}\n", i,
                       T.translation().x(), T.translation().y(), T.translation().z(), q.x(), q.y(), q.z(), q.w());
  }
  if (!graph.T_world_node.empty()) out += "FIX 0\n";
  for (const auto& e : graph.edges) out += (e.active ? "" : "# REJECTED ") + edgeLine(e) + "\n";
  return out;
}

void writeG2o(const std::string& path, const PoseGraph& graph) { writeFileAtomic(path, toG2oText(graph)); }

PoseGraph parseG2o(const std::string& text, const std::string& source) {
  PoseGraph graph;
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  std::vector<bool> seen;
  auto read = [&](std::istringstream& ls, double& v) {
    if (!(ls >> v) || !std::isfinite(v)) fail("{}:{}: expected a finite number in '{}'", source, line_no, line);
  };
  while (std::getline(in, line)) {
    ++line_no;
    std::string body = line;
    bool active = true;
    const std::string rejected = "# REJECTED ";
    if (body.rfind(rejected, 0) == 0) {
      body = body.substr(rejected.size());
      active = false;
    }
    std::istringstream ls(body);
    std::string tag;
    if (!(ls >> tag) || tag[0] == '#') continue;
    if (tag == "VERTEX_SE3:QUAT") {
      int id = -1;
      if (!(ls >> id) || id < 0) fail("{}:{}: bad vertex id in '{}'", source, line_no, line);
      std::array<double, 7> v{};
      for (double& x : v) read(ls, x);
      if (std::size_t(id) >= graph.T_world_node.size()) {
        graph.T_world_node.resize(id + 1, Eigen::Isometry3d::Identity());
        seen.resize(id + 1, false);
      }
      if (seen[id]) fail("{}:{}: vertex {} defined twice", source, line_no, id);
      seen[id] = true;
      const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
      if (q.norm() < 1e-9) fail("{}:{}: vertex {} has a zero quaternion", source, line_no, id);
      graph.T_world_node[id] = se3::fromTranslationQuaternion({v[0], v[1], v[2]}, q);
    } else if (tag == "EDGE_SE3:QUAT") {
      PoseGraphEdge e;
      if (!(ls >> e.from >> e.to)) fail("{}:{}: bad edge ids in '{}'", source, line_no, line);
      std::array<double, 7> v{};
      for (double& x : v) read(ls, x);
      const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
      if (q.norm() < 1e-9) fail("{}:{}: edge {} -> {} has a zero quaternion", source, line_no, e.from, e.to);
      e.T_from_to = se3::fromTranslationQuaternion({v[0], v[1], v[2]}, q);
      Matrix6d info;
      for (int r = 0; r < 6; ++r)
        for (int c = r; c < 6; ++c) {
          read(ls, info(r, c));
          info(c, r) = info(r, c);
        }
      const Matrix6d S_inv = g2oScale().inverse();
      e.information = S_inv.transpose() * info * S_inv;
      e.kind = e.to == e.from + 1 ? EdgeKind::Sequential : EdgeKind::Loop;
      e.active = active;
      graph.edges.push_back(e);
    } else if (tag == "FIX") {
      continue;  // node 0 is always the gauge here
    } else {
      fail("{}:{}: unsupported g2o element '{}' (only VERTEX_SE3:QUAT, EDGE_SE3:QUAT, FIX)", source, line_no, tag);
    }
  }
  for (std::size_t i = 0; i < seen.size(); ++i)
    if (!seen[i]) fail("{}: vertex {} is missing (ids must be 0..N-1)", source, i);
  for (const auto& e : graph.edges)
    if (e.from < 0 || e.to < 0 || std::size_t(e.from) >= seen.size() || std::size_t(e.to) >= seen.size() ||
        e.from == e.to)
      fail("{}: edge {} -> {} names a missing vertex", source, e.from, e.to);
  return graph;
}

PoseGraph readG2o(const std::string& path) { return parseG2o(readFileBytes(path), path); }

}  // namespace rgbdslam
