#include "rgbdslam/odometry/projective_icp.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <array>
#include <cmath>

#include "rgbdslam/core/parallel.h"

namespace rgbdslam {
namespace {

/// Normal equations of the point-to-plane error, upper triangle of J^T J packed (21) plus J^T r (6).
struct NormalEquations {
  std::array<double, 21> JtJ{};
  std::array<double, 6> Jtr{};
  double r2 = 0.0;  // sum of weighted squared residuals
  int count = 0;

  /// Adds a row's float sums (see RowSums).
  template <typename Sums>
  void addSums(const Sums& o) {
    for (int i = 0; i < 21; ++i) JtJ[i] += double(o.JtJ[i]);
    for (int i = 0; i < 6; ++i) Jtr[i] += double(o.Jtr[i]);
    r2 += double(o.r2);
    count += o.count;
  }
  NormalEquations& operator+=(const NormalEquations& o) {
    for (int i = 0; i < 21; ++i) JtJ[i] += o.JtJ[i];
    for (int i = 0; i < 6; ++i) Jtr[i] += o.Jtr[i];
    r2 += o.r2;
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

/// The same sums over one image row in float (a row holds at most a few hundred pairs, so float keeps ~6
/// digits; rows are summed in double). Float products vectorise; the double ones were the ICP's hot spot.
struct RowSums {
  float JtJ[21] = {};
  float Jtr[6] = {};
  float r2 = 0.0f;
  int count = 0;
  void add(const float J[6], float r, float w) {
    addPhotometric(J, r, w);
    r2 += w * r * r;
    ++count;
  }
  /// A row into the normal equations only. Photometric rows go here: count and r2 stay geometric, so the inlier
  /// ratio and the residual-based sigma of the information matrix keep their meaning.
  void addPhotometric(const float J[6], float r, float w) {
    int k = 0;
    for (int i = 0; i < 6; ++i) {
      const float wJi = w * J[i];
      for (int j = i; j < 6; ++j) JtJ[k++] += wJi * J[j];
      Jtr[i] += wJi * r;
    }
  }
};

/// z^-power, without a libm call for the default power 2.
inline float depthWeight(float z, float power) {
  if (power == 2.0f) return 1.0f / (z * z);
  return std::pow(z, -power);
}

NormalEquations accumulate(const PyramidLevel& src, const PyramidLevel& dst, const Eigen::Isometry3d& T_dst_src,
                           const ProjectiveIcpOptions& options, int level, int stride, int* valid_source) {
  const Eigen::Matrix3f R = T_dst_src.linear().cast<float>();
  const Eigen::Vector3f t = T_dst_src.translation().cast<float>();
  const float fx = float(dst.camera.fx), fy = float(dst.camera.fy);
  const float cx = float(dst.camera.cx), cy = float(dst.camera.cy);
  const int dw = dst.vertices.width(), dh = dst.vertices.height();
  // A coarse pixel spans 2^level fine ones, so on slanted surfaces projective pairs lie further apart:
  // the gate grows with the level, or coarse levels would lose exactly the grazing floor and walls that
  // constrain the motion.
  const float max_distance = options.max_distance * float(1 << level);
  const float max_d2 = max_distance * max_distance;
  const float min_cos = std::cos(options.max_normal_angle_deg * float(M_PI) / 180.0f);
  const float huber = options.huber_delta;
  const float depth_power = options.depth_weight_power;
  const int rows = (src.vertices.height() + stride - 1) / stride;
  const bool photometric = options.photometric_weight > 0.0f && !src.intensity.empty() && !dst.intensity.empty() &&
                           level < options.photometric_levels;
  const float lambda = options.photometric_weight, huber_c = options.photometric_huber;

  struct Partial {
    NormalEquations eq;
    int valid = 0;
  };
  const Partial total = parallelReduce(
      0, rows, Partial{},
      [&](int row, Partial& acc) {
        const int v = row * stride;
        const Eigen::Vector3f* vrow = src.vertices.row(v);
        const Eigen::Vector3f* nrow = src.normals.row(v);
        RowSums row_sums;
        int valid = 0;  // counted locally: a store through `acc` could alias the captured options for the compiler
        for (int u = 0; u < src.vertices.width(); u += stride) {
          const Eigen::Vector3f& p = vrow[u];
          if (!validVertex(p) || !validNormal(nrow[u])) continue;
          ++valid;
          const Eigen::Vector3f q = R * p + t;  // source point in the target camera
          if (q.z() <= 0.0f) continue;
          const float inv_z = 1.0f / q.z();
          const float fu = fx * q.x() * inv_z + cx + 0.5f, fv = fy * q.y() * inv_z + cy + 0.5f;
          if (!(fu >= 0.0f && fv >= 0.0f && fu < float(dw) && fv < float(dh))) continue;
          const int pu = int(fu), pv = int(fv);  // truncation of a non-negative value: round to nearest
          const Eigen::Vector3f& m = dst.vertices(pu, pv);
          const Eigen::Vector3f& n = dst.normals(pu, pv);
          if (!validVertex(m) || !validNormal(n)) continue;
          const Eigen::Vector3f diff = q - m;
          if (diff.squaredNorm() > max_d2) continue;
          if ((R * nrow[u]).dot(n) < min_cos) continue;
          const float r = n.dot(diff);
          const Eigen::Matrix<float, 1, 6> J = pointToPlaneJacobian(q, n);
          float w = (huber > 0.0f && std::abs(r) > huber) ? huber / std::abs(r) : 1.0f;
          // Structured-light depth noise grows as z^2 (Khoshelham & Elberink 2012): weight by z^-power.
          if (depth_power != 0.0f) w *= depthWeight(m.z(), depth_power);
          row_sums.add(J.data(), r, w);
          float rc = 0.0f, Jc[6];
          if (photometric && photometricResidual(dst, q, src.intensity(u, v), rc, Jc)) {
            const float wc = lambda * ((huber_c > 0.0f && std::abs(rc) > huber_c) ? huber_c / std::abs(rc) : 1.0f);
            row_sums.addPhotometric(Jc, rc, wc);
          }
        }
        acc.eq.addSums(row_sums);
        acc.valid += valid;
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
  if (!(q.z() > 0.0f)) return false;
  const float fx = float(target.camera.fx), fy = float(target.camera.fy);
  const float inv_z = 1.0f / q.z();
  const float u = fx * q.x() * inv_z + float(target.camera.cx), v = fy * q.y() * inv_z + float(target.camera.cy);
  const GreyImage& I = target.intensity;
  if (!(u >= 0.0f && v >= 0.0f && u < float(I.width() - 1) && v < float(I.height() - 1))) return false;
  const int u0 = int(u), v0 = int(v);
  const float a = u - float(u0), b = v - float(v0);
  const DepthImage& d = target.depth;
  if (!(d(u0, v0) > 0.0f && d(u0 + 1, v0) > 0.0f && d(u0, v0 + 1) > 0.0f && d(u0 + 1, v0 + 1) > 0.0f)) return false;
  const float i00 = I(u0, v0), i10 = I(u0 + 1, v0), i01 = I(u0, v0 + 1), i11 = I(u0 + 1, v0 + 1);
  r = (1.0f - b) * ((1.0f - a) * i00 + a * i10) + b * ((1.0f - a) * i01 + a * i11) - source_intensity;
  const float dI_du = (1.0f - b) * (i10 - i00) + b * (i11 - i01);
  const float dI_dv = (1.0f - a) * (i01 - i00) + a * (i11 - i10);
  // grad I . d pi / d q
  const Eigen::Vector3f g(dI_du * fx * inv_z, dI_dv * fy * inv_z,
                          -(dI_du * fx * q.x() + dI_dv * fy * q.y()) * inv_z * inv_z);
  const Eigen::Vector3f qxg = q.cross(g);  // g . (phi x q) = phi . (q x g)
  J[0] = g.x(), J[1] = g.y(), J[2] = g.z(), J[3] = qxg.x(), J[4] = qxg.y(), J[5] = qxg.z();
  return true;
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
  for (int level = levels - 1; level >= 0; --level) {
    const int stride = level < int(options.level_strides.size()) ? std::max(1, options.level_strides[level])
                       : level == 0                              ? std::max(1, options.finest_level_stride)
                                                                 : 1;
    for (int it = 0; it < options.iterations[level]; ++it) {
      int valid_source = 0;
      const NormalEquations eq =
          accumulate(source.levels[level], target.levels[level], T, options, level, stride, &valid_source);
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
      result.rmse = std::sqrt(eq.r2 / eq.count);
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
