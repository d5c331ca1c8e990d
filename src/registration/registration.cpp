// The ICP-family registration engine; see include/rgbdslam/registration/registration.h for the references.
#include "rgbdslam/registration/registration.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <optional>
#include <memory>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"
#include "rgbdslam/core/timer.h"

namespace rgbdslam {

struct RegistrationTargetCache::Entry {
  Entry(const RegistrationCloud& cloud, int d, const RegistrationOptions& o)
      : target(&cloud), size(cloud.size()), dimension(d), backend(o.search), options(o.search_options),
        alpha(o.alpha), unit(o.photogeometric_unit) {}
  bool matches(const RegistrationCloud& cloud, int d, const RegistrationOptions& o) const {
    return target == &cloud && size == cloud.size() && dimension == d && backend == o.search &&
           options == o.search_options && alpha == o.alpha && unit == o.photogeometric_unit;
  }
  template <int D>
  std::unique_ptr<NearestNeighbourSearch<D>>& search() {
    if constexpr (D == 3) {
      return search3;
    } else {
      return search6;
    }
  }

  const RegistrationCloud* target;
  std::size_t size;
  int dimension;
  std::string backend;
  SearchOptions options;
  float alpha, unit;
  std::unique_ptr<NearestNeighbourSearch<3>> search3;
  std::unique_ptr<NearestNeighbourSearch<6>> search6;
};

struct RegistrationTargetCacheAccess {
  static std::unique_ptr<RegistrationTargetCache::Entry>& entry(RegistrationTargetCache& c) { return c.entry_; }
  static void countBuild(RegistrationTargetCache& c) { ++c.builds_; }
};

RegistrationTargetCache::RegistrationTargetCache() = default;
RegistrationTargetCache::~RegistrationTargetCache() = default;
RegistrationTargetCache::RegistrationTargetCache(const RegistrationTargetCache&) {}
RegistrationTargetCache& RegistrationTargetCache::operator=(const RegistrationTargetCache& other) {
  if (this != &other) clear();
  return *this;
}
RegistrationTargetCache::RegistrationTargetCache(RegistrationTargetCache&&) noexcept = default;
RegistrationTargetCache& RegistrationTargetCache::operator=(RegistrationTargetCache&&) noexcept = default;
void RegistrationTargetCache::clear() {
  entry_.reset();
  builds_ = 0;
}

namespace {

void appendLandmark(Landmarks& out, const Landmarks& in, std::size_t i) {
  out.x.push_back(in.x[i]);
  out.y.push_back(in.y[i]);
  out.z.push_back(in.z[i]);
  out.r.push_back(in.r[i]);
  out.g.push_back(in.g[i]);
  out.b.push_back(in.b[i]);
  out.u.push_back(in.u[i]);
  out.v.push_back(in.v[i]);
}

void checkLandmarkArrays(const Landmarks& l) {
  const std::size_t n = l.x.size();
  if (l.y.size() != n || l.z.size() != n || l.r.size() != n || l.g.size() != n || l.b.size() != n ||
      l.u.size() != n || l.v.size() != n)
    fail("registration cloud: landmark arrays differ in size (x has {}, y {}, z {}, r {}, g {}, b {}, u {}, v {})",
         n, l.y.size(), l.z.size(), l.r.size(), l.g.size(), l.b.size(), l.u.size(), l.v.size());
}

}  // namespace

RegistrationCloud makeRegistrationCloud(const Landmarks& landmarks, const NormalMap& normals) {
  checkLandmarkArrays(landmarks);
  RegistrationCloud cloud;
  for (std::size_t i = 0; i < landmarks.size(); ++i) {
    const int u = landmarks.u[i], v = landmarks.v[i];
    if (u < 0 || v < 0 || u >= normals.width() || v >= normals.height()) continue;
    const Eigen::Vector3f& n = normals(u, v);
    if (!validNormal(n) || !n.allFinite()) continue;
    appendLandmark(cloud.landmarks, landmarks, i);
    cloud.normals.push_back(n.normalized());
  }
  return cloud;
}

RegistrationCloud makeRegistrationCloud(const Landmarks& landmarks) {
  checkLandmarkArrays(landmarks);
  RegistrationCloud cloud;
  cloud.landmarks = landmarks;
  return cloud;
}

void fillCurvature(RegistrationCloud& cloud, const VertexMap& vertices, int radius) {
  if (radius < 1) fail("fillCurvature: radius = {} must be at least 1", radius);
  const Landmarks& l = cloud.landmarks;
  cloud.curvature.assign(l.size(), 0.0f);
  parallelFor(
      0, static_cast<int>(l.size()),
      [&](int i) {
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        Eigen::Matrix3d sum_outer = Eigen::Matrix3d::Zero();
        int count = 0;
        for (int dv = -radius; dv <= radius; ++dv)
          for (int du = -radius; du <= radius; ++du) {
            const int u = l.u[i] + du, v = l.v[i] + dv;
            if (u < 0 || v < 0 || u >= vertices.width() || v >= vertices.height()) continue;
            const Eigen::Vector3f& p = vertices(u, v);
            if (!validVertex(p)) continue;
            const Eigen::Vector3d pd = p.cast<double>();
            sum += pd;
            sum_outer += pd * pd.transpose();
            ++count;
          }
        if (count < 5) return;
        const Eigen::Vector3d mean = sum / count;
        const Eigen::Matrix3d C = sum_outer / count - mean * mean.transpose();
        const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(C, Eigen::EigenvaluesOnly);
        const double trace = eig.eigenvalues().sum();
        cloud.curvature[i] = trace > 0.0 ? static_cast<float>(std::max(0.0, eig.eigenvalues()[0]) / trace) : 0.0f;
      },
      64);
}

// ---- names

std::string toString(RegistrationMetric metric) {
  switch (metric) {
    case RegistrationMetric::PointToPoint: return "point-to-point";
    case RegistrationMetric::PointToPlane: return "point-to-plane";
    case RegistrationMetric::Generalized: return "gicp";
    case RegistrationMetric::Nicp: return "nicp";
  }
  return "?";
}
std::string toString(RegistrationSolver solver) {
  switch (solver) {
    case RegistrationSolver::Horn: return "horn";
    case RegistrationSolver::GaussNewton: return "gauss-newton";
    case RegistrationSolver::LevenbergMarquardt: return "levenberg-marquardt";
  }
  return "?";
}
std::string toString(RobustKernel kernel) {
  switch (kernel) {
    case RobustKernel::None: return "none";
    case RobustKernel::Huber: return "huber";
    case RobustKernel::Tukey: return "tukey";
  }
  return "?";
}
RegistrationMetric parseRegistrationMetric(const std::string& name) {
  for (auto m : {RegistrationMetric::PointToPoint, RegistrationMetric::PointToPlane, RegistrationMetric::Generalized,
                 RegistrationMetric::Nicp})
    if (toString(m) == name) return m;
  fail("unknown registration metric '{}' (valid: point-to-point, point-to-plane, gicp, nicp)", name);
}
RegistrationSolver parseRegistrationSolver(const std::string& name) {
  for (auto s : {RegistrationSolver::Horn, RegistrationSolver::GaussNewton, RegistrationSolver::LevenbergMarquardt})
    if (toString(s) == name) return s;
  fail("unknown registration solver '{}' (valid: horn, gauss-newton, levenberg-marquardt)", name);
}
RobustKernel parseRobustKernel(const std::string& name) {
  for (auto k : {RobustKernel::None, RobustKernel::Huber, RobustKernel::Tukey})
    if (toString(k) == name) return k;
  fail("unknown robust kernel '{}' (valid: none, huber, tukey)", name);
}

void validate(const RegistrationOptions& o) {
  const auto names = searchBackendNames();
  if (std::find(names.begin(), names.end(), o.search) == names.end())
    fail("registration: unknown search backend '{}' (valid: bf, kdtree, rbc-exact, rbc-approx)", o.search);
  if (!(o.alpha >= 0.0f && o.alpha <= 1.0f)) fail("registration: alpha = {} must lie in [0, 1]", o.alpha);
  if (o.solver == RegistrationSolver::Horn && o.metric != RegistrationMetric::PointToPoint)
    fail("registration: the horn solver is closed-form point-to-point only, not {}", toString(o.metric));
  if (!(o.delta > 0.0f)) fail("registration: delta = {} must be positive", o.delta);
  if (!(o.photogeometric_unit > 0.0f) || !std::isfinite(o.photogeometric_unit))
    fail("registration: photogeometric_unit = {} must be a positive number of metres", o.photogeometric_unit);
  if (!(o.max_distance > 0.0f)) fail("registration: max_distance = {} must be positive", o.max_distance);
  if (o.coarse_iterations < 0) fail("registration: coarse_iterations = {} must be >= 0", o.coarse_iterations);
  if (o.coarse_iterations > 0 && !(o.coarse_max_distance > 0.0f))
    fail("registration: coarse_max_distance = {} must be positive", o.coarse_max_distance);
  if (!(o.max_normal_angle >= 0.0f)) fail("registration: max_normal_angle = {} must be >= 0", o.max_normal_angle);
  if (o.max_iterations < 1) fail("registration: max_iterations = {} must be at least 1", o.max_iterations);
  if (!(o.min_translation_step >= 0.0) || !(o.min_rotation_step >= 0.0))
    fail("registration: convergence thresholds must be >= 0");
  if (!(o.kernel_scale > 0.0)) fail("registration: kernel_scale = {} must be positive", o.kernel_scale);
  if (!(o.gicp_epsilon > 0.0 && o.gicp_epsilon <= 1.0))
    fail("registration: gicp_epsilon = {} must lie in (0, 1]", o.gicp_epsilon);
  if (!(o.nicp_normal_weight >= 0.0)) fail("registration: nicp_normal_weight = {} must be >= 0", o.nicp_normal_weight);
  if (!(o.nicp_max_curvature_ratio >= 0.0f))
    fail("registration: nicp_max_curvature_ratio = {} must be >= 0", o.nicp_max_curvature_ratio);
  if (o.min_inliers < 6) fail("registration: min_inliers = {} must be at least 6", o.min_inliers);
  if (!(o.min_eigenvalue_ratio >= 0.0)) fail("registration: min_eigenvalue_ratio must be >= 0");
  if (!(o.lm_initial_lambda > 0.0)) fail("registration: lm_initial_lambda must be positive");
}

// ---- residuals

double pointToPlaneResidual(const Eigen::Vector3d& q, const Eigen::Vector3d& target, const Eigen::Vector3d& n_target,
                            Eigen::Matrix<double, 1, 6>* J) {
  // d(n . (exp(delta) q))/d delta = n^T [I, -q^] = [n^T, (q x n)^T].
  if (J) {
    const Eigen::Vector3d qxn = q.cross(n_target);
    *J << n_target.x(), n_target.y(), n_target.z(), qxn.x(), qxn.y(), qxn.z();
  }
  return n_target.dot(q - target);
}

Eigen::Matrix3d planeCovariance(const Eigen::Vector3d& n, double epsilon) {
  // R diag(epsilon, 1, 1) R^T with the first axis along n, i.e. I - (1 - epsilon) n n^T (Segal et al. Sect. III-B).
  return Eigen::Matrix3d::Identity() - (1.0 - epsilon) * n * n.transpose();
}

Eigen::Matrix3d gicpWhitening(const Eigen::Matrix3d& C_target, const Eigen::Matrix3d& C_source_in_target) {
  const Eigen::Matrix3d information = (C_target + C_source_in_target).inverse();
  // L^T with L L^T = information (Cholesky), so |L^T e|^2 = e^T information e.
  const Eigen::LLT<Eigen::Matrix3d> llt(information);
  return llt.matrixL().transpose();
}

Eigen::Vector3d gicpResidual(const Eigen::Vector3d& q, const Eigen::Vector3d& target, const Eigen::Matrix3d& whitening,
                             Matrix36d* J) {
  if (J) *J = whitening * se3::pointJacobian(q);
  return whitening * (q - target);
}

Vector6d nicpResidual(const Eigen::Vector3d& q, const Eigen::Vector3d& rotated_source_normal,
                      const Eigen::Vector3d& target, const Eigen::Vector3d& n_target, Matrix6d* J) {
  Vector6d r;
  r << q - target, rotated_source_normal - n_target;
  if (J) {
    // Point rows: [I, -q^]; normal rows: a left rotation acts on R n_s alone: [0, -(R n_s)^].
    J->setZero();
    J->topRows<3>() = se3::pointJacobian(q);
    J->block<3, 3>(3, 3) = -so3::hat(rotated_source_normal);
  }
  return r;
}

namespace {

bool g_generic_normal_equations = false;  ///< setGenericNormalEquationsForTest

struct Pair {
  int source;
  int target;
};

/// Sum over correspondences of the whitened system: H = J^T W J, g = J^T W r, cost = sum w |r|^2.
struct NormalEquations {
  Matrix6d H = Matrix6d::Zero();
  Vector6d g = Vector6d::Zero();
  double cost = 0.0;
  int rows = 0;
  NormalEquations& operator+=(const NormalEquations& o) {
    H += o.H;
    g += o.g;
    cost += o.cost;
    rows += o.rows;
    return *this;
  }
};

/// Point-to-point (Eq. 6) sufficient statistics of weighted pairs at a pose: with q = T p, t the target point,
/// r = q - t and J = [I, -q^], everything the normal equations and Horn's closed form need comes from these sums,
/// so one pass over the pairs serves both (instead of a 6x6 product per pair plus Horn's two passes).
struct PointSums {
  double weight = 0.0;
  Eigen::Vector3d q = Eigen::Vector3d::Zero(), t = Eigen::Vector3d::Zero();
  Eigen::Vector3d r = Eigen::Vector3d::Zero(), q_cross_r = Eigen::Vector3d::Zero();
  Eigen::Matrix3d qq = Eigen::Matrix3d::Zero(), qt = Eigen::Matrix3d::Zero();
  double cost = 0.0;
  int rows = 0;
  PointSums& operator+=(const PointSums& o) {
    weight += o.weight;
    q += o.q;
    t += o.t;
    r += o.r;
    q_cross_r += o.q_cross_r;
    qq += o.qq;
    qt += o.qt;
    cost += o.cost;
    rows += o.rows;
    return *this;
  }
  void add(double w, const Eigen::Vector3d& qi, const Eigen::Vector3d& ti) {
    const Eigen::Vector3d ri = qi - ti;
    weight += w;
    q += w * qi;
    t += w * ti;
    r += w * ri;
    q_cross_r += w * qi.cross(ri);
    qq.noalias() += (w * qi) * qi.transpose();
    qt.noalias() += (w * qi) * ti.transpose();
    cost += w * ri.squaredNorm();
    rows += 3;
  }
  /// J^T W J = sum w [[I, -q^], [q^, |q|^2 I - q q^T]], J^T W r = sum w [r; q x r].
  NormalEquations normalEquations() const {
    NormalEquations ne;
    ne.H.topLeftCorner<3, 3>() = weight * Eigen::Matrix3d::Identity();
    ne.H.topRightCorner<3, 3>() = -so3::hat(q);
    ne.H.bottomLeftCorner<3, 3>() = so3::hat(q);
    ne.H.bottomRightCorner<3, 3>() = qq.trace() * Eigen::Matrix3d::Identity() - qq;
    ne.g << r, q_cross_r;
    ne.cost = cost;
    ne.rows = rows;
    return ne;
  }
};

template <int Rows>
void addRows(NormalEquations& acc, double w, const Vector6d& r, const Matrix6d& J) {
  const auto Jr = J.template topRows<Rows>();
  acc.H.noalias() += w * Jr.transpose() * Jr;
  acc.g.noalias() += w * Jr.transpose() * r.template head<Rows>();
}

double kernelWeight(RobustKernel kernel, double residual_norm, double scale) {
  switch (kernel) {
    case RobustKernel::None: return 1.0;
    case RobustKernel::Huber: return residual_norm <= scale ? 1.0 : scale / residual_norm;
    case RobustKernel::Tukey: {
      if (residual_norm >= scale) return 0.0;
      const double s = 1.0 - (residual_norm / scale) * (residual_norm / scale);
      return s * s;
    }
  }
  return 1.0;
}

class Engine {
 public:
  Engine(const RegistrationCloud& source, const RegistrationCloud& target, const RegistrationOptions& options)
      : source_(source), target_(target), o_(options) {
    const auto toPoints = [](const Landmarks& l) {
      std::vector<Eigen::Vector3d> p(l.size());
      for (std::size_t i = 0; i < l.size(); ++i) p[i] = Eigen::Vector3d(l.x[i], l.y[i], l.z[i]);
      return p;
    };
    source_points_ = toPoints(source.landmarks);
    target_points_ = toPoints(target.landmarks);
    const auto toNormals = [](const std::vector<Eigen::Vector3f>& n) {
      std::vector<Eigen::Vector3d> out(n.size());
      for (std::size_t i = 0; i < n.size(); ++i) out[i] = n[i].cast<double>();
      return out;
    };
    source_normals_ = toNormals(source.normals);
    target_normals_ = toNormals(target.normals);
    if (o_.metric == RegistrationMetric::Generalized || o_.metric == RegistrationMetric::Nicp) {
      target_covariance_.resize(target_normals_.size());
      for (std::size_t i = 0; i < target_normals_.size(); ++i)
        target_covariance_[i] = planeCovariance(target_normals_[i], o_.gicp_epsilon);
    }
    if (o_.metric == RegistrationMetric::Generalized) {
      source_covariance_.resize(source_normals_.size());
      for (std::size_t i = 0; i < source_normals_.size(); ++i)
        source_covariance_[i] = planeCovariance(source_normals_[i], o_.gicp_epsilon);
    }
  }

  /// Whitened residual block of a pair at pose T: rows r[0..dim), J rows likewise, the rest zero (fixed-size
  /// 6-row blocks keep the accumulation free of dynamic-size expressions).
  int block(const Eigen::Isometry3d& T, const Pair& pair, Vector6d& r, Matrix6d& J) const {
    r.setZero();
    J.setZero();
    const Eigen::Vector3d q = T * source_points_[pair.source];
    const Eigen::Vector3d& t = target_points_[pair.target];
    switch (o_.metric) {
      case RegistrationMetric::PointToPoint: {
        r.head<3>() = q - t;
        J.topRows<3>() = se3::pointJacobian(q);
        return 3;
      }
      case RegistrationMetric::PointToPlane: {
        Eigen::Matrix<double, 1, 6> row;
        r[0] = pointToPlaneResidual(q, t, target_normals_[pair.target], &row);
        J.row(0) = row;
        return 1;
      }
      case RegistrationMetric::Generalized: {
        const Eigen::Matrix3d& R = T.linear();
        // Scaled by 2 epsilon so the whitened residual is ~ the point-to-plane distance in metres (the kernel
        // scale is then in metres); a constant factor does not move the minimum.
        const Eigen::Matrix3d W =
            std::sqrt(2.0 * o_.gicp_epsilon) *
            gicpWhitening(target_covariance_[pair.target], R * source_covariance_[pair.source] * R.transpose());
        Matrix36d J3;
        r.head<3>() = gicpResidual(q, t, W, &J3);
        J.topRows<3>() = J3;
        return 3;
      }
      case RegistrationMetric::Nicp: {
        Matrix6d J6;
        const Vector6d e = nicpResidual(q, T.linear() * source_normals_[pair.source], t, target_normals_[pair.target], &J6);
        // Point information of the target surface, scaled like GICP's: 1 along n, epsilon in the plane; the
        // square root of epsilon I + (1 - epsilon) n n^T is sqrt(epsilon) I + (1 - sqrt(epsilon)) n n^T.
        const Eigen::Vector3d& n = target_normals_[pair.target];
        const double se = std::sqrt(o_.gicp_epsilon);
        const Eigen::Matrix3d Wp = se * Eigen::Matrix3d::Identity() + (1.0 - se) * n * n.transpose();
        const double wn = std::sqrt(o_.nicp_normal_weight);
        r.head<3>() = Wp * e.head<3>();
        r.tail<3>() = wn * e.tail<3>();
        J.topRows<3>() = Wp * J6.topRows<3>();
        J.bottomRows<3>() = wn * J6.bottomRows<3>();
        return 6;
      }
    }
    return 0;
  }

  /// Robust (IRLS) weights of the pairs at pose T.
  std::vector<double> weights(const Eigen::Isometry3d& T, const std::vector<Pair>& pairs) const {
    std::vector<double> w(pairs.size(), 1.0);
    if (o_.kernel == RobustKernel::None) return w;
    parallelFor(
        0, static_cast<int>(pairs.size()),
        [&](int k) {
          Vector6d r;
          Matrix6d J;
          const int dim = block(T, pairs[k], r, J);
          static_cast<void>(dim);
          w[k] = kernelWeight(o_.kernel, r.norm(), o_.kernel_scale);
        },
        256);
    return w;
  }

  /// Point-to-point sums over the pairs at pose T (deterministic reduction, like accumulate()).
  PointSums pointSums(const Eigen::Isometry3d& T, const std::vector<Pair>& pairs, const std::vector<double>& w) const {
    return tbb::parallel_deterministic_reduce(
        tbb::blocked_range<int>(0, static_cast<int>(pairs.size()), 1024), PointSums{},
        [&](const tbb::blocked_range<int>& range, PointSums acc) {
          for (int k = range.begin(); k != range.end(); ++k)
            if (w[k] > 0.0) acc.add(w[k], T * source_points_[pairs[k].source], target_points_[pairs[k].target]);
          return acc;
        },
        [](PointSums a, const PointSums& b) { return a += b; });
  }

  /// Point-to-plane (Eq. 7) normal equations by fused sums: r = n . (q - t), J = [n, q x n] per pair, H += w J J^T
  /// on the upper triangle only (mirrored at the end), g += w r J; the same pairs, the same deterministic blocks
  /// as the generic path (tested against it), without a 6x6 block per pair.
  NormalEquations planeSums(const Eigen::Isometry3d& T, const std::vector<Pair>& pairs, const std::vector<double>& w,
                            bool with_jacobian) const {
    struct Sums {
      double h[21] = {};
      double g[6] = {};
      double cost = 0.0;
      int rows = 0;
    };
    const Eigen::Matrix3d R = T.linear();
    const Eigen::Vector3d tr = T.translation();
    const Sums total = tbb::parallel_deterministic_reduce(
        tbb::blocked_range<int>(0, static_cast<int>(pairs.size()), 512), Sums{},
        [&](const tbb::blocked_range<int>& range, Sums acc) {
          for (int k = range.begin(); k != range.end(); ++k) {
            const double wk = w[k];
            if (wk <= 0.0) continue;
            const Eigen::Vector3d q = R * source_points_[pairs[k].source] + tr;
            const Eigen::Vector3d& n = target_normals_[pairs[k].target];
            const double r = n.dot(q - target_points_[pairs[k].target]);
            acc.cost += wk * r * r;
            acc.rows += 1;
            if (!with_jacobian) continue;
            const Eigen::Vector3d c = q.cross(n);
            const double J[6] = {n.x(), n.y(), n.z(), c.x(), c.y(), c.z()};
            int e = 0;
            for (int a = 0; a < 6; ++a) {
              const double wa = wk * J[a];
              acc.g[a] += wa * r;
              for (int b = a; b < 6; ++b) acc.h[e++] += wa * J[b];
            }
          }
          return acc;
        },
        [](Sums a, const Sums& b) {
          for (int e = 0; e < 21; ++e) a.h[e] += b.h[e];
          for (int e = 0; e < 6; ++e) a.g[e] += b.g[e];
          a.cost += b.cost;
          a.rows += b.rows;
          return a;
        });
    NormalEquations ne;
    int e = 0;
    for (int a = 0; a < 6; ++a) {
      ne.g[a] = total.g[a];
      for (int b = a; b < 6; ++b) ne.H(a, b) = ne.H(b, a) = total.h[e++];
    }
    ne.cost = total.cost;
    ne.rows = total.rows;
    return ne;
  }

  NormalEquations accumulate(const Eigen::Isometry3d& T, const std::vector<Pair>& pairs, const std::vector<double>& w,
                             bool with_jacobian) const {
    if (o_.metric == RegistrationMetric::PointToPoint) return pointSums(T, pairs, w).normalEquations();
    if (o_.metric == RegistrationMetric::PointToPlane && !g_generic_normal_equations)
      return planeSums(T, pairs, w, with_jacobian);
    // Deterministic reduction (fixed blocks, fixed join tree): the same pairs give bit-identical systems on every
    // run and thread count, so exact search backends reproduce brute force exactly.
    const auto add = [&](int k, NormalEquations& acc) {
      if (w[k] <= 0.0) return;
      Vector6d r;
      Matrix6d J;
      const int dim = block(T, pairs[k], r, J);
      acc.cost += w[k] * r.squaredNorm();
      acc.rows += dim;
      if (with_jacobian) {
        // Fixed-size row counts: a point-to-plane row costs a rank-1 update, not a 6x6 product.
        if (dim == 1)
          addRows<1>(acc, w[k], r, J);
        else if (dim == 3)
          addRows<3>(acc, w[k], r, J);
        else
          addRows<6>(acc, w[k], r, J);
      }
    };
    return tbb::parallel_deterministic_reduce(
        tbb::blocked_range<int>(0, static_cast<int>(pairs.size()), 512), NormalEquations{},
        [&](const tbb::blocked_range<int>& range, NormalEquations acc) {
          for (int k = range.begin(); k != range.end(); ++k) add(k, acc);
          return acc;
        },
        [](NormalEquations a, const NormalEquations& b) { return a += b; });
  }

  const std::vector<Eigen::Vector3d>& sourcePoints() const { return source_points_; }
  const std::vector<Eigen::Vector3d>& targetPoints() const { return target_points_; }
  const std::vector<Eigen::Vector3d>& sourceNormals() const { return source_normals_; }
  const std::vector<Eigen::Vector3d>& targetNormals() const { return target_normals_; }

 private:
  const RegistrationCloud& source_;
  const RegistrationCloud& target_;
  const RegistrationOptions& o_;
  std::vector<Eigen::Vector3d> source_points_, target_points_, source_normals_, target_normals_;
  std::vector<Eigen::Matrix3d> target_covariance_, source_covariance_;
};

/// Nearest-neighbour association in D = 3 (Eq. 3) or D = 6 (Eq. 4) dimensions, with the rejection tests.
template <int D>
class Associator {
 public:
  using Point = Eigen::Matrix<float, D, 1>;

  Associator(const RegistrationCloud& source, const RegistrationCloud& target, const Engine& engine,
             const RegistrationOptions& o, RegistrationTargetCache* cache)
      : source_(source), target_(target), engine_(engine), o_(o) {
    if (!cache) {
      owned_ = buildSearch();
      search_ = owned_.get();
      return;
    }
    std::unique_ptr<RegistrationTargetCache::Entry>& entry = RegistrationTargetCacheAccess::entry(*cache);
    if (!entry || !entry->matches(target, D, o)) {
      entry = std::make_unique<RegistrationTargetCache::Entry>(target, D, o);
      entry->search<D>() = buildSearch();
      RegistrationTargetCacheAccess::countBuild(*cache);
    }
    search_ = entry->search<D>().get();
  }

  double constructionMs() const { return construction_ms_; }

  std::vector<Pair> associate(const Eigen::Isometry3d& T, float max_distance) {
    const Eigen::Isometry3f Tf = T.cast<float>();
    const Landmarks& s = source_.landmarks;
    const float geometry_weight = std::sqrt(1.0f - o_.alpha) / (D == 6 ? o_.photogeometric_unit : 1.0f),
                colour_weight = std::sqrt(o_.alpha);
    const int n = static_cast<int>(source_.size());
    queries_.resize(n);
    constexpr int kGrain = 1024;  // points per task of the per-point loops below
    parallelFor(0, (n + kGrain - 1) / kGrain, [&](int b) {
      for (int i = b * kGrain, end = std::min(n, i + kGrain); i < end; ++i) {
        const Eigen::Vector3f q = Tf * Eigen::Vector3f(s.x[i], s.y[i], s.z[i]);
        if constexpr (D == 3) {
          queries_[i] = q;
        } else {
          // Element-wise: GCC 12 mis-warns on the comma initialiser of a 6-vector from a 3-vector.
          Point& x = queries_[i];
          x[0] = geometry_weight * q.x();
          x[1] = geometry_weight * q.y();
          x[2] = geometry_weight * q.z();
          x[3] = colour_weight * s.r[i];
          x[4] = colour_weight * s.g[i];
          x[5] = colour_weight * s.b[i];
        }
      }
    });
    // delta bounds the Eq. 4 distance (Sect. 4.1); in 3-D it coincides with a second d_max.
    // In 6-D the search space's lengths are in units of photogeometric_unit; delta is given in metres.
    const float delta = D == 6 ? o_.delta / o_.photogeometric_unit : o_.delta;
    // The same 1-NN as knn(k = 1), bit for bit; rbc-approx reuses what it can prove unchanged since the last
    // iteration (NearestNeighbourSearch::nearestWithMemory).
    search_->nearestWithMemory(std::span<const Point>(queries_), memory_, neighbours_,
                               std::isfinite(delta) ? delta : Search::kNoLimit);
    const bool check_normals = o_.max_normal_angle > 0.0f && source_.hasNormals() && target_.hasNormals();
    const double min_cos = std::cos(static_cast<double>(o_.max_normal_angle));
    const bool check_curvature = o_.metric == RegistrationMetric::Nicp && o_.nicp_max_curvature_ratio > 0.0f &&
                                 source_.curvature.size() == source_.size() &&
                                 target_.curvature.size() == target_.size();
    const double max_d2 = static_cast<double>(max_distance) * max_distance;
    // Rejection tests in parallel into per-point flags, then an ordered compaction (same pairs, same order).
    keep_.resize(n);
    parallelFor(0, (n + kGrain - 1) / kGrain, [&](int b) {
      for (int i = b * kGrain, end = std::min(n, i + kGrain); i < end; ++i)
        keep_[i] = accept(T, i, max_d2, check_normals, min_cos, check_curvature);
    });
    std::vector<Pair> pairs;
    pairs.reserve(n);
    for (int i = 0; i < n; ++i)
      if (keep_[i]) pairs.push_back({i, neighbours_[i].index});
    return pairs;
  }

 private:
  bool accept(const Eigen::Isometry3d& T, int i, double max_d2, bool check_normals, double min_cos,
              bool check_curvature) const {
    const Neighbour& nb = neighbours_[i];
    if (!nb.found()) return false;
    const Eigen::Vector3d q = T * engine_.sourcePoints()[i];
    if ((q - engine_.targetPoints()[nb.index]).squaredNorm() > max_d2) return false;
    if (check_normals && (T.linear() * engine_.sourceNormals()[i]).dot(engine_.targetNormals()[nb.index]) < min_cos)
      return false;
    if (check_curvature) {
      // NICP's matching test on the surface variation (Serafin & Grisetti Sect. IV): similar curvature only.
      const double a = std::max(1e-6f, source_.curvature[i]), b = std::max(1e-6f, target_.curvature[nb.index]);
      if (std::max(a, b) / std::min(a, b) > o_.nicp_max_curvature_ratio) return false;
    }
    return true;
  }

  using Search = NearestNeighbourSearch<D>;

  /// The target's search structure (Eq. 3's 3-D points or Eq. 4's 6-D rows), built once per registration (seed
  /// 000 Sect. 3.3) unless a cache holds it; timed on its own.
  std::unique_ptr<Search> buildSearch() {
    std::unique_ptr<Search> search = makeNearestNeighbourSearch<D>(o_.search, o_.search_options);
    std::vector<Point> points(target_.size());
    if constexpr (D == 3) {
      for (std::size_t i = 0; i < target_.size(); ++i)
        points[i] = Point(target_.landmarks.x[i], target_.landmarks.y[i], target_.landmarks.z[i]);
    } else {
      const std::vector<float> rows = packPhotogeometric(target_.landmarks, o_.alpha, o_.photogeometric_unit);
      for (std::size_t i = 0; i < target_.size(); ++i) points[i] = Eigen::Map<const Point>(rows.data() + D * i);
    }
    const Timer timer;
    search->build(points);
    construction_ms_ = timer.elapsedMs();
    return search;
  }

  const RegistrationCloud& source_;
  const RegistrationCloud& target_;
  const Engine& engine_;
  const RegistrationOptions& o_;
  std::unique_ptr<Search> owned_;  ///< without a cache
  const Search* search_ = nullptr;
  std::vector<Point> queries_;
  std::vector<Neighbour> neighbours_;
  SearchMemory memory_;
  std::vector<char> keep_;
  double construction_ms_ = 0.0;
};

/// Horn's closed form (1987) for the weighted point-to-point problem of Eq. 6 on fixed pairs: the unit quaternion
/// is the eigenvector of the largest eigenvalue of the symmetric 4x4 matrix N built from the cross-covariance.
/// Returns the increment dT with t ~ dT q for the current source points q = T p.
/// The cross-covariance comes from the one-pass sums: sum w (q - q_mean)(t - t_mean)^T = sum w q t^T - W q_mean
/// t_mean^T (double precision; landmark coordinates are metres, so the cancellation is harmless).
Eigen::Isometry3d hornIncrement(const PointSums& sums) {
  const double weight_sum = sums.weight;
  if (!(weight_sum > 0.0)) return Eigen::Isometry3d::Identity();
  const Eigen::Vector3d q_mean = sums.q / weight_sum, t_mean = sums.t / weight_sum;
  const Eigen::Matrix3d S = sums.qt - weight_sum * q_mean * t_mean.transpose();  // S_ab = sum w q'_a t'_b
  const double xx = S(0, 0), xy = S(0, 1), xz = S(0, 2), yx = S(1, 0), yy = S(1, 1), yz = S(1, 2), zx = S(2, 0),
               zy = S(2, 1), zz = S(2, 2);
  Eigen::Matrix4d N;
  N << xx + yy + zz, yz - zy, zx - xz, xy - yx,  //
      yz - zy, xx - yy - zz, xy + yx, zx + xz,   //
      zx - xz, xy + yx, -xx + yy - zz, yz + zy,  //
      xy - yx, zx + xz, yz + zy, -xx - yy + zz;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(N);
  const Eigen::Vector4d v = eig.eigenvectors().col(3);  // ascending eigenvalues: the last is the largest
  const Eigen::Quaterniond q(v[0], v[1], v[2], v[3]);
  Eigen::Isometry3d dT = Eigen::Isometry3d::Identity();
  dT.linear() = q.normalized().toRotationMatrix();
  dT.translation() = t_mean - dT.linear() * q_mean;
  return dT;
}

/// True when H has a (numerically) unobservable direction: smallest / largest eigenvalue below ratio.
bool degenerate(const Matrix6d& H, double ratio) {
  if (!H.allFinite()) return true;
  const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(H, Eigen::EigenvaluesOnly);
  const double largest = eig.eigenvalues()[5];
  return !(largest > 0.0) || eig.eigenvalues()[0] < ratio * largest;
}

template <int D>
RegistrationResult registerWith(const RegistrationCloud& source, const RegistrationCloud& target,
                                const Eigen::Isometry3d& T_init, const RegistrationOptions& o,
                                RegistrationTargetCache* cache) {
  const Timer total;
  RegistrationResult result;
  result.T_target_source = T_init;
  const auto finish = [&](const std::string& failure) {
    result.valid = failure.empty();
    result.failure = failure;
    result.total_ms = total.elapsedMs();
    return result;
  };
  const Engine engine(source, target, o);
  Associator<D> associator(source, target, engine, o, cache);
  result.construction_ms = associator.constructionMs();

  Eigen::Isometry3d T = T_init;
  double lambda = -1.0;  // LM damping, set from the first system
  std::vector<Pair> pairs;
  std::vector<double> w;
  // One stage of iterations rejecting by `gate`; "" or why it failed. T, result.iterations and result.converged
  // follow it; `pairs` holds the last association.
  const auto iterate = [&](float gate, int max_iterations) -> std::string {
    result.converged = false;
    for (int iteration = 0; iteration < max_iterations; ++iteration) {
      const Timer timer;
      pairs = associator.associate(T, gate);
      result.association_ms.push_back(timer.elapsedMs());
      if (static_cast<int>(pairs.size()) < o.min_inliers)
        return fmt::format("{} correspondences at iteration {}, fewer than min_inliers = {}", pairs.size(),
                           result.iterations, o.min_inliers);
      w = engine.weights(T, pairs);
      Eigen::Isometry3d dT = Eigen::Isometry3d::Identity();
      // Horn: one pass gives both the system (for the degeneracy test) and the closed form's sums.
      PointSums sums;
      if (o.solver == RegistrationSolver::Horn) sums = engine.pointSums(T, pairs, w);
      const NormalEquations ne =
          o.solver == RegistrationSolver::Horn ? sums.normalEquations() : engine.accumulate(T, pairs, w, true);
      if (degenerate(ne.H, o.min_eigenvalue_ratio))
        return fmt::format("degenerate geometry at iteration {}: J^T W J is rank-deficient for {}", result.iterations,
                           toString(o.metric));
      if (o.solver == RegistrationSolver::Horn) {
        dT = hornIncrement(sums);
      } else if (o.solver == RegistrationSolver::GaussNewton) {
        const Vector6d step = -ne.H.ldlt().solve(ne.g);
        dT = se3::exp(step);
      } else {
        // Levenberg-Marquardt on the fixed pairs and weights (seed 003 Sect. III-B, LSQICP): damp the diagonal,
        // accept a step only if it lowers the cost, adapt lambda by factors of 10.
        if (lambda < 0.0) lambda = o.lm_initial_lambda;
        bool accepted = false;
        for (int attempt = 0; attempt < 10 && !accepted; ++attempt) {
          Matrix6d A = ne.H;
          A.diagonal() += lambda * ne.H.diagonal();
          const Vector6d step = -A.ldlt().solve(ne.g);
          const Eigen::Isometry3d candidate = se3::exp(step);
          const double cost = engine.accumulate(candidate * T, pairs, w, false).cost;
          if (std::isfinite(cost) && cost <= ne.cost) {
            dT = candidate;
            accepted = true;
            lambda = std::max(lambda / 10.0, 1e-12);
          } else {
            lambda *= 10.0;
          }
        }
      }
      if (!se3::isValid(dT, 1e-4)) return fmt::format("non-finite increment at iteration {}", result.iterations);
      T = se3::orthonormalize(dT * T);  // Eq. 8, accumulated on the left
      result.T_target_source = T;
      ++result.iterations;
      result.iteration_ms.push_back(timer.elapsedMs());
      if (dT.translation().norm() < o.min_translation_step && so3::angle(dT.linear()) < o.min_rotation_step) {
        result.converged = true;
        break;
      }
    }
    return {};
  };

  // Quality at the final pose with `gate`: inliers, RMS distance, and the information of the estimate. After
  // convergence the last step moved the pose by < 0.01 mm, so the last pairs stand (one nearest-neighbour pass
  // saved); otherwise associate again at the final pose.
  const auto judge = [&](float gate, bool fresh) -> std::string {
    if (fresh || !result.converged) pairs = associator.associate(T, gate);
    result.inliers = static_cast<int>(pairs.size());
    result.inlier_ratio = source.size() > 0 ? double(pairs.size()) / double(source.size()) : 0.0;
    if (static_cast<int>(pairs.size()) < o.min_inliers)
      return fmt::format("{} correspondences at the final pose, fewer than min_inliers = {}", pairs.size(),
                         o.min_inliers);
    double sum_d2 = 0.0;
    for (const Pair& p : pairs)
      sum_d2 += (T * engine.sourcePoints()[p.source] - engine.targetPoints()[p.target]).squaredNorm();
    result.rmse = std::sqrt(sum_d2 / pairs.size());
    w = engine.weights(T, pairs);
    const NormalEquations ne = engine.accumulate(T, pairs, w, true);
    // Floor of (1 micrometre)^2: noise-free synthetic data must not give an infinite information.
    result.sigma2 = std::max(ne.cost / std::max(1, ne.rows - 6), 1e-12);
    result.information = ne.H / result.sigma2;
    if (degenerate(ne.H, o.min_eigenvalue_ratio))
      return fmt::format("degenerate geometry at the final pose for {}", toString(o.metric));
    return {};
  };

  // Two-stage gate (RegistrationOptions::coarse_*): a wide gate brings the pose within reach of the tight one on
  // the same search structure; a failed coarse stage restarts the tight one from the initial guess, a failed tight
  // stage falls back to the coarse pose.
  std::optional<Eigen::Isometry3d> T_coarse;
  if (o.coarse_iterations > 0 && o.coarse_max_distance > o.max_distance) {
    if (iterate(o.coarse_max_distance, o.coarse_iterations).empty()) {
      T_coarse = T;
    } else {
      T = T_init;
      result.T_target_source = T;
    }
  }
  const std::string failure = iterate(o.max_distance, o.max_iterations);
  if (failure.empty()) return finish(judge(o.max_distance, false));
  if (!T_coarse) return finish(failure);
  T = *T_coarse;
  result.T_target_source = T;
  return finish(judge(o.coarse_max_distance, true));
}

}  // namespace

void setGenericNormalEquationsForTest(bool generic) { g_generic_normal_equations = generic; }

RegistrationResult registerClouds(const RegistrationCloud& source, const RegistrationCloud& target,
                                  const Eigen::Isometry3d& T_target_source_init, const RegistrationOptions& options,
                                  RegistrationTargetCache* target_cache) {
  validate(options);
  checkLandmarkArrays(source.landmarks);
  checkLandmarkArrays(target.landmarks);
  RegistrationResult result;
  result.T_target_source = se3::isValid(T_target_source_init, 1e-4) ? T_target_source_init
                                                                     : Eigen::Isometry3d::Identity();
  if (!se3::isValid(T_target_source_init, 1e-4)) {
    result.failure = "initial guess is not a finite rigid transform";
    return result;
  }
  const auto needs = [&](bool ok, const char* what) {
    if (!ok) result.failure = what;
    return ok;
  };
  const bool plane_like = options.metric != RegistrationMetric::PointToPoint;
  const bool both_normals = options.metric == RegistrationMetric::Generalized ||
                            options.metric == RegistrationMetric::Nicp;
  if (!needs(static_cast<int>(source.size()) >= options.min_inliers &&
                 static_cast<int>(target.size()) >= options.min_inliers,
             "too few points (fewer than min_inliers in source or target)") ||
      !needs(!plane_like || target.normals.size() == target.size(), "the metric needs one normal per target landmark") ||
      !needs(!both_normals || source.normals.size() == source.size(),
             "the metric needs one normal per source landmark") ||
      !needs(options.max_normal_angle <= 0.0f ||
                 (source.normals.size() == source.size() && target.normals.size() == target.size()),
             "the normal-angle check needs normals in both clouds"))
    return result;
  if (options.alpha > 0.0f) return registerWith<6>(source, target, T_target_source_init, options, target_cache);
  return registerWith<3>(source, target, T_target_source_init, options, target_cache);
}

}  // namespace rgbdslam
