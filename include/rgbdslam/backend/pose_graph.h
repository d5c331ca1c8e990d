#pragma once
// The pose graph of the back-end (seed 002 Sect. III-3/4): one node per sub-map origin (T_world_submap), sequential
// edges between consecutive sub-maps and loop edges from verified loop closures, each with a 6x6 information
// matrix; optimised with Ceres (the Ceres pose_graph_3d layout: translation + unit quaternion per node, the first
// node held constant to fix the gauge), with a robust loss on loop edges so that one wrong loop cannot wreck the
// map; read and written in the g2o text format (VERTEX_SE3:QUAT / EDGE_SE3:QUAT).
//
// Edge error (the g2o EdgeSE3 error, so that the information means the same in both):
//   Delta = T_ab_meas^-1 * T_world_a^-1 * T_world_b,   e = [t(Delta); 2 vec(q(Delta))]  (q with w >= 0),
// which is the right-perturbation twist (rho, phi) of Delta to first order. Our information matrices are in
// (rho, phi) = (t, 2 vec q); g2o's are in (t, vec q), so writing scales the rotation rows/columns by 2.
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "rgbdslam/core/se3.h"

namespace rgbdslam {

enum class EdgeKind { Sequential, Loop };

struct PoseGraphEdge {
  int from = 0, to = 0;                                      ///< node ids (indices)
  Eigen::Isometry3d T_from_to = Eigen::Isometry3d::Identity();  ///< measured pose of `to` in `from`
  Matrix6d information = Matrix6d::Identity();               ///< of e (above), symmetric positive definite
  EdgeKind kind = EdgeKind::Sequential;
  bool active = true;  ///< false: rejected as an outlier, left out of the optimisation
  /// Inactive, but evidence the gate keeps (optimizePoseGraphConsistent): a loop that confirmed the graph when it
  /// was found. It adds no correction (and so none of its noise), but a result that breaks it is inconsistent.
  bool witness = false;
};

struct PoseGraph {
  std::vector<Eigen::Isometry3d> T_world_node;  ///< node i's pose; node 0 is the gauge (held fixed)
  std::vector<PoseGraphEdge> edges;
  std::size_t loopEdges() const;
};

/// e of an edge at the graph's current poses (the formula above).
Vector6d edgeError(const PoseGraph& graph, const PoseGraphEdge& edge);
/// e^T I e.
double edgeChi2(const PoseGraph& graph, const PoseGraphEdge& edge);

/// Converts the information of a left-perturbation twist of T (exp(d) T, as registerClouds reports it for
/// T_target_source) into the information of the right perturbation (T exp(d)) used by the edge error:
/// d_left = Ad_T d_right, so I_right = Ad_T^T I_left Ad_T.
Matrix6d leftToRightInformation(const Eigen::Isometry3d& T, const Matrix6d& information_left);

struct PoseGraphOptimizerOptions {
  std::string loop_loss = "cauchy";  ///< on loop edges: "none", "huber" or "cauchy"
  double loop_loss_scale = 3.0;      ///< the loss's scale on the whitened residual norm (sqrt chi2)
  double outlier_chi2 = 50.0;        ///< after optimising, loop edges with chi2 above this are deactivated and the
                                     ///< graph optimised again (0 = never deactivate)
  int max_outlier_rounds = 10;
  int max_iterations = 100;
  int num_threads = 1;  ///< 1 keeps results bit-identical run to run
};

struct PoseGraphReport {
  bool converged = false;
  int iterations = 0;  ///< summed over the rounds
  int rounds = 0;
  double initial_cost = 0, final_cost = 0;
  double ms = 0;
  std::vector<std::size_t> deactivated;  ///< indices of loop edges deactivated as outliers in this call
};

/// Throws Error naming the bad option (unknown loss, non-positive scale or iterations).
void validate(const PoseGraphOptimizerOptions& options);

/// Optimises the active edges in place (inactive edges are ignored, and stay inactive). Needs >= 1 node; edges must
/// name existing nodes (Error otherwise) and carry finite, symmetric positive-definite information (Error naming
/// the edge). Node 0 is held fixed. Nodes without any active edge keep their pose.
PoseGraphReport optimizePoseGraph(PoseGraph& graph, const PoseGraphOptimizerOptions& options = {});

/// The "never worse" gate of issue 17: an optimisation is applied only when it is consistent, i.e. every active
/// sequential (odometry) edge stays within its covariance (chi2 <= sequential_chi2_max, the 99.9 % quantile of
/// chi2(6)) and the accepted loops' summed chi2 does not rise (it drops when a new loop is closed). When it is not,
/// the loop edge that disagrees most with the optimised graph is deactivated and the graph re-optimised from the
/// poses it had before (so a bad edge's pull is undone, not optimised away from), up to max_rounds; a graph that
/// stays inconsistent keeps its poses, and its loops' active flags, from before the call. Witness edges (inactive
/// confirming loops) are held to the same bound as the sequential ones: an optimisation may not push one beyond
/// max(its chi2 before, sequential_chi2_max).
struct ConsistencyGateOptions {
  bool enabled = true;
  double sequential_chi2_max = 22.458;
  double loop_chi2_tolerance = 0.5;  ///< absolute slack on "the loops' chi2 does not rise"
  /// The back-end keeps its confirming loops as witness edges (above); false: it does not (the gate before).
  bool witnesses = true;
  int max_rounds = 10;
};

struct ConsistentOptimisationReport {
  /// Summed over the rounds; deactivated = the outlier rounds' drops (undone, like gate_dropped, when not applied).
  PoseGraphReport optimisation;
  bool applied = false;                  ///< false: the poses are the ones from before the call
  std::string reason;                    ///< why a round (or the result) was rejected
  std::vector<std::size_t> gate_dropped;  ///< loop edges deactivated by the gate (tried only, when not applied)
  double loop_chi2_before = 0, loop_chi2_after = 0;  ///< active loops (final set), before / after
  double max_sequential_chi2 = 0;        ///< after, over active sequential edges
  double max_witness_chi2 = 0;           ///< after, over witness edges (confirming loops)
  int rounds = 0;
};

ConsistentOptimisationReport optimizePoseGraphConsistent(PoseGraph& graph, const PoseGraphOptimizerOptions& options,
                                                         const ConsistencyGateOptions& gate = {});

/// g2o text: "VERTEX_SE3:QUAT id x y z qx qy qz qw" per node, "FIX 0", then "EDGE_SE3:QUAT a b x y z qx qy qz qw"
/// + the 21 upper-triangular entries (row-major) of the information in g2o's (t, vec q) coordinates per active
/// edge. Inactive (rejected) edges are kept as comment lines "# REJECTED EDGE_SE3:QUAT ...", which g2o skips.
/// The edge kind is not stored: reading, an edge a -> a + 1 is sequential and any other a loop (the back-end never
/// closes a loop between consecutive sub-maps). 17 significant digits, so a round trip is exact up to the
/// quaternion's normalisation. Written atomically.
void writeG2o(const std::string& path, const PoseGraph& graph);
std::string toG2oText(const PoseGraph& graph);
/// Reads what writeG2o writes, and plain g2o SE3 files (ids must be 0..N-1, each vertex once). Edges between
/// non-consecutive ids count as loops. Throws Error naming the file and line for malformed input.
PoseGraph readG2o(const std::string& path);
PoseGraph parseG2o(const std::string& text, const std::string& source_name);

}  // namespace rgbdslam
