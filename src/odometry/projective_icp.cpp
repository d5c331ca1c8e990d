#include "rgbdslam/odometry/projective_icp.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <array>
#include <cmath>
#include <vector>

#include "odometry/icp_kernels.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"

namespace rgbdslam {
namespace {

/// Normal equations of the point-to-plane error, upper triangle of J^T J packed (21) plus J^T r (6).
struct NormalEquations {
  std::array<double, 21> JtJ{};
  std::array<double, 6> Jtr{};
  double r2 = 0.0;  // sum of weighted squared residuals
  double e2 = 0.0;  // sum of squared residuals (m^2)
  int count = 0;

  /// Adds a row's float sums (see RowSums).
  template <typename Sums>
  void addSums(const Sums& o) {
    for (int i = 0; i < 21; ++i) JtJ[i] += double(o.JtJ[i]);
    for (int i = 0; i < 6; ++i) Jtr[i] += double(o.Jtr[i]);
    r2 += double(o.r2);
    e2 += double(o.e2);
    count += o.count;
  }
  NormalEquations& operator+=(const NormalEquations& o) {
    for (int i = 0; i < 21; ++i) JtJ[i] += o.JtJ[i];
    for (int i = 0; i < 6; ++i) Jtr[i] += o.Jtr[i];
    r2 += o.r2;
    e2 += o.e2;
    count += o.count;
    return *this;
  }
  Matrix6d hessian() const {
    Matrix6d H;
    int k = 0;
    for (int i = 0; i < 6; ++i)
      for (int j = i; j < 6; ++j) H(i, j) = H(j, i) = JtJ[k++];
    return H;
  }
  Vector6d gradient() const { return Eigen::Map<const Vector6d>(Jtr.data()); }
};

icp_kernels::LevelView levelView(const PyramidLevel& level) {
  static_assert(sizeof(Eigen::Vector3f) == 3 * sizeof(float), "vertex and normal maps are packed xyz");
  icp_kernels::LevelView view;
  view.vertices = level.vertices.data() ? level.vertices.data()->data() : nullptr;
  view.normals = level.normals.data() ? level.normals.data()->data() : nullptr;
  view.w = level.vertices.width(), view.h = level.vertices.height();
  view.fx = float(level.camera.fx), view.fy = float(level.camera.fy);
  view.cx = float(level.camera.cx), view.cy = float(level.camera.cy);
  return view;
}

icp_kernels::IntensityView intensityView(const PyramidLevel& level) {
  icp_kernels::IntensityView view;
  view.intensity = level.intensity.data();
  view.depth = level.depth.data();
  view.w = level.intensity.width(), view.h = level.intensity.height();
  view.fx = float(level.camera.fx), view.fy = float(level.camera.fy);
  view.cx = float(level.camera.cx), view.cy = float(level.camera.cy);
  return view;
}

NormalEquations accumulate(const PyramidLevel& src, const icp_kernels::LevelView& src_view, const PyramidLevel& dst,
                           const Eigen::Isometry3d& T_dst_src, const ProjectiveIcpOptions& options, int level, int stride,
                           int* valid_source) {
  icp_kernels::PairGates gates;
  const Eigen::Matrix3f R = T_dst_src.linear().cast<float>();
  const Eigen::Vector3f t = T_dst_src.translation().cast<float>();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) gates.R[3 * i + j] = R(i, j);
    gates.t[i] = t[i];
  }
  // A coarse pixel spans 2^level fine ones, so on slanted surfaces projective pairs lie further apart:
  // the gate grows with the level, or coarse levels would lose exactly the grazing floor and walls that
  // constrain the motion.
  const float max_distance = options.max_distance * float(1 << level);
  gates.max_d2 = max_distance * max_distance;
  gates.min_cos = std::cos(options.max_normal_angle_deg * float(M_PI) / 180.0f);
  gates.huber = options.huber_delta;
  gates.depth_power = options.depth_weight_power;
  const icp_kernels::LevelView dst_view = levelView(dst);
  const int rows = (src.vertices.height() + stride - 1) / stride;
  const bool photometric = options.photometric_weight > 0.0f && !src.intensity.empty() && !dst.intensity.empty() &&
                           level < options.photometric_levels;
  const float lambda = options.photometric_weight, huber_c = options.photometric_huber;
  const int row_pairs = (src.vertices.width() + stride - 1) / stride;
  if (photometric && (dst.depth.width() != dst.intensity.width() || dst.depth.height() != dst.intensity.height()))
    fail("projective ICP: the target level's intensity is {}x{}, its depth {}x{}", dst.intensity.width(),
         dst.intensity.height(), dst.depth.width(), dst.depth.height());
  const icp_kernels::IntensityView dst_intensity = photometric ? intensityView(dst) : icp_kernels::IntensityView{};

  struct Partial {
    NormalEquations eq;
    int valid = 0;
  };
  const Partial total = parallelReduce(
      0, rows, Partial{},
      [&](int row, Partial& acc) {
        const int v = row * stride;
        icp_kernels::RowSums row_sums;
        static thread_local std::vector<icp_kernels::Pair> pairs;
        int n_pairs = 0;
        if (photometric) pairs.resize(std::size_t(row_pairs));
        icp_kernels::accumulateRow(src_view, dst_view, gates, v, stride, row_sums, photometric ? pairs.data() : nullptr,
                                   &n_pairs);
        // The photometric term on the geometric pairs (Sect. 3 of seed 003's colour variant).
        if (n_pairs > 0) icp_kernels::photometricRow(dst_intensity, src.intensity.row(v), pairs.data(), n_pairs, lambda, huber_c, row_sums);
        acc.eq.addSums(row_sums);
        acc.valid += row_sums.valid;
      },
      [](Partial a, const Partial& b) {
        a.eq += b.eq;
        a.valid += b.valid;
        return a;
      });
  *valid_source = total.valid;
  return total.eq;
}

}  // namespace

bool photometricResidual(const PyramidLevel& target, const Eigen::Vector3f& q, float source_intensity, float& r,
                         float J[6]) {
  if (target.depth.width() != target.intensity.width() || target.depth.height() != target.intensity.height())
    return false;
  return icp_kernels::photometricPair(intensityView(target), q.x(), q.y(), q.z(), source_intensity, r, J);
}

int icpLevelStride(const ProjectiveIcpOptions& options, int level) {
  if (level < int(options.level_strides.size())) return std::max(1, options.level_strides[level]);
  return level == 0 ? std::max(1, options.finest_level_stride) : 1;
}

std::vector<int> icpLevelStrides(const ProjectiveIcpOptions& options, int levels) {
  std::vector<int> strides(std::size_t(std::max(0, levels)));
  for (int l = 0; l < levels; ++l) strides[l] = icpLevelStride(options, l);
  return strides;
}

IcpResult alignProjectivePointToPlane(const FramePyramid& source, const FramePyramid& target,
                                      const Eigen::Isometry3d& T_target_source_init,
                                      const ProjectiveIcpOptions& options) {
  IcpResult result;
  result.T_target_source = T_target_source_init;
  const int levels = std::min<int>({int(options.iterations.size()), int(source.levels.size()), int(target.levels.size())});
  if (levels == 0) {
    result.failure = "no pyramid levels";
    return result;
  }
  Eigen::Isometry3d T = T_target_source_init;
  bool any_level_ok = false, degenerate_coarse_level = false;
  // The source levels' strided pixels as planes (icp_kernels::LevelView::packed), in the calling thread's buffer,
  // kept from call to call; a call nested on the same thread (a task it ran while waiting for its own) has its own.
  static thread_local std::vector<float> packed_buffer;
  static thread_local bool packed_busy = false;
  std::vector<float> nested_buffer;
  std::vector<float>& packed = packed_busy ? nested_buffer : packed_buffer;
  struct Busy {
    bool& flag;
    const bool was;
    explicit Busy(bool& f) : flag(f), was(f) { flag = true; }
    ~Busy() { flag = was; }
  } busy(packed_busy);
  for (int level = levels - 1; level >= 0; --level) {
    const int stride = icpLevelStride(options, level);
    // Packed once for the level's iterations.
    const PyramidLevel& src = source.levels[level];
    icp_kernels::LevelView src_view = levelView(src);
    if (src_view.vertices && src_view.normals && options.iterations[level] > 0) {
      const int rows = (src_view.h + stride - 1) / stride, pitch = icp_kernels::packedPitch(src_view.w, stride);
      packed.resize(std::size_t(rows) * 6 * std::size_t(pitch));
      float* planes = packed.data();  // the tasks below run on other threads: not their thread_local
      parallelFor(0, rows, [&](int row) {
        icp_kernels::packSourceRows(src_view, stride, row, row + 1, planes + std::size_t(row) * 6 * pitch);
      }, 8);
      src_view.packed = planes, src_view.packed_pitch = pitch, src_view.packed_stride = stride;
    }
    for (int it = 0; it < options.iterations[level]; ++it) {
      int valid_source = 0;
      const NormalEquations eq =
          accumulate(src, src_view, target.levels[level], T, options, level, stride, &valid_source);
      result.inliers = eq.count;
      result.inlier_ratio = valid_source > 0 ? double(eq.count) / valid_source : 0.0;
      if (eq.count < options.min_inliers) {
        result.failure = "too few correspondences (" + std::to_string(eq.count) + ") at level " + std::to_string(level);
        break;
      }
      const Matrix6d H = eq.hessian();
      const Vector6d g = eq.gradient();
      const double lambda_min = Eigen::SelfAdjointEigenSolver<Matrix6d>(H / eq.count, Eigen::EigenvaluesOnly)
                                    .eigenvalues()
                                    .minCoeff();
      result.min_eigenvalue = lambda_min;
      if (!(lambda_min > options.min_eigenvalue)) {
        result.failure = "degenerate geometry (min eigenvalue " + std::to_string(lambda_min) + ") at level " +
                         std::to_string(level);
        // A coarse level only initialises the finer ones: skip it, keeping the pose, and let the finer levels
        // (more detail, and the photometric term on the finest) decide; degeneracy at level 0 fails.
        if (level > 0) degenerate_coarse_level = true;
        break;
      }
      const Vector6d delta = -H.ldlt().solve(g);
      if (!delta.allFinite()) {
        result.failure = "non-finite update";
        break;
      }
      const double sigma2 = std::max(eq.r2 / eq.count, 1e-12);
      // The point-to-plane residual in metres: the weighted one (sigma2) scales with the depth weights (z^-3 at
      // z metres) and would read as a few millimetres less than the pairs are apart.
      result.rmse = std::sqrt(eq.e2 / eq.count);
      result.information = H / sigma2;
      result.failure.clear();
      any_level_ok = true;
      T = se3::exp(delta) * T;
      ++result.iterations;
      if (delta.head<3>().norm() < options.stop_translation &&
          delta.tail<3>().norm() * 180.0 / M_PI < options.stop_rotation_deg)
        break;
    }
    if (degenerate_coarse_level) {
      degenerate_coarse_level = false;
      result.failure.clear();
      continue;
    }
    if (!result.failure.empty()) break;
  }
  result.valid = any_level_ok && result.failure.empty();
  if (se3::isValid(T, 1e-3)) result.T_target_source = se3::orthonormalize(T);
  else {
    result.valid = false;
    result.failure = "invalid pose";
  }
  return result;
}

}  // namespace rgbdslam
