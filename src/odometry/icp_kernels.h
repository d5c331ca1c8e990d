#pragma once
// The per-pair body of projective point-to-plane ICP (KinectFusion Sect. 3.5, Eq. 16-17: projective data
// association, then the linearised point-to-plane error) on plain data: one source row against the target
// level's vertex and normal maps. projective_icp.cpp calls it per row and adds the photometric term; icp_simd.cpp
// has the Highway version, tested against the scalar one here (same pairs, same sums to float rounding).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>

namespace rgbdslam::icp_kernels {

/// A pyramid level as plain data: packed xyz vertex and normal maps (camera frame), w x h, and its intrinsics.
struct LevelView {
  const float* vertices = nullptr;
  const float* normals = nullptr;
  int w = 0, h = 0;
  float fx = 0, fy = 0, cx = 0, cy = 0;
  /// Optional, on a source level (packSourceRows): its pixels on every packed_stride-th row and column as six
  /// planes per such row (x, y, z, nx, ny, nz), packed_pitch floats each, zero past the row. The vector row kernel
  /// then loads a vector of source pixels per plane instead of gathering them from the packed xyz maps (half of
  /// its gathers; the values, and so the sums, are the same).
  const float* packed = nullptr;
  int packed_pitch = 0, packed_stride = 0;
};

/// The pitch of packSourceRows' planes for a level w pixels wide at `stride`: whole vectors of any x86 target.
inline int packedPitch(int w, int stride) { return ((w + stride - 1) / stride + 15) / 16 * 16; }

/// Source rows [row_begin, row_end) of the stride-th rows (v = row * stride) into `out` (packed_pitch floats per
/// plane, six planes per row, from row_begin's), as LevelView::packed lays them out.
inline void packSourceRows(const LevelView& src, int stride, int row_begin, int row_end, float* out) {
  const int pitch = packedPitch(src.w, stride), lanes = (src.w + stride - 1) / stride;
  for (int row = row_begin; row < row_end; ++row) {
    const std::size_t at = std::size_t(row) * stride * src.w * 3;
    float* planes = out + std::size_t(row - row_begin) * 6 * pitch;
    for (int k = 0; k < pitch; ++k)
      for (int c = 0; c < 6; ++c) {
        const float* map = c < 3 ? src.vertices : src.normals;
        planes[std::size_t(c) * pitch + k] = k < lanes ? map[at + std::size_t(k) * stride * 3 + c % 3] : 0.0f;
      }
  }
}

struct PairGates {
  float R[9] = {}, t[3] = {};  ///< T_target_source, R row-major
  float max_d2 = 0;            ///< squared pair distance gate
  float min_cos = 0;           ///< cosine of the largest normal angle
  float huber = 0;             ///< Huber width (m), 0 = none
  float depth_power = 0;       ///< pairs weighted by target z^-power (0 = none)
};

/// Sums of one row: the upper triangle of J^T W J (21), J^T W r (6), sum of w r^2, the pair count, and the
/// source pixels with a valid vertex and normal.
struct RowSums {
  float JtJ[21] = {};
  float Jtr[6] = {};
  float r2 = 0.0f;  ///< sum of w r^2 (the weights: Huber and depth), for the information matrix
  float e2 = 0.0f;  ///< sum of r^2 (metres squared), for the reported rmse
  int count = 0;
  int valid = 0;
  void add(const float J[6], float r, float w) {
    addRow(J, r, w);
    r2 += w * r * r;
    e2 += r * r;
    ++count;
  }
  void addRow(const float J[6], float r, float w) {
    int k = 0;
    for (int i = 0; i < 6; ++i) {
      const float wJi = w * J[i];
      for (int j = i; j < 6; ++j) JtJ[k++] += wJi * J[j];
      Jtr[i] += wJi * r;
    }
  }
};

/// A pair found in the row, for the caller's photometric term: the source pixel and its point in the target.
struct Pair {
  int u = 0;
  float q[3] = {};
};

/// The depth-weight powers the vector row kernel computes by multiplication; others run the scalar loop (powf).
inline bool depthPowerHasVectorPath(float power) { return power == 0.0f || power == 2.0f || power == 3.0f; }

inline float depthWeight(float z, float power) {
  if (power == 2.0f) return 1.0f / (z * z);
  if (power == 3.0f) return 1.0f / (z * z * z);
  return std::pow(z, -power);
}

/// Pairs source row v (pixels 0, stride, 2 stride, ...) with the target and adds them to `sums`; with `pairs`,
/// also lists each pair (at most ceil(w / stride)), `*n_pairs` of them. Scalar.
inline void accumulateRowScalar(const LevelView& src, const LevelView& dst, const PairGates& g, int v, int stride,
                                RowSums& sums, Pair* pairs, int* n_pairs) {
  const float* vrow = src.vertices + std::size_t(v) * src.w * 3;
  const float* nrow = src.normals + std::size_t(v) * src.w * 3;
  int n = 0;
  for (int u = 0; u < src.w; u += stride) {
    const float* p = vrow + 3 * u;
    const float* np = nrow + 3 * u;
    if (!(p[2] > 0.0f) || !(np[0] * np[0] + (np[1] * np[1] + np[2] * np[2]) > 0.5f)) continue;
    ++sums.valid;
    const float qx = g.R[0] * p[0] + g.R[1] * p[1] + g.R[2] * p[2] + g.t[0];
    const float qy = g.R[3] * p[0] + g.R[4] * p[1] + g.R[5] * p[2] + g.t[1];
    const float qz = g.R[6] * p[0] + g.R[7] * p[1] + g.R[8] * p[2] + g.t[2];
    if (qz <= 0.0f) continue;
    const float inv_z = 1.0f / qz;
    const float fu = dst.fx * qx * inv_z + dst.cx + 0.5f, fv = dst.fy * qy * inv_z + dst.cy + 0.5f;
    if (!(fu >= 0.0f && fv >= 0.0f && fu < float(dst.w) && fv < float(dst.h))) continue;
    const std::size_t t = (std::size_t(int(fv)) * dst.w + std::size_t(int(fu))) * 3;  // round to nearest
    const float* m = dst.vertices + t;
    const float* nn = dst.normals + t;
    if (!(m[2] > 0.0f) || !(nn[0] * nn[0] + (nn[1] * nn[1] + nn[2] * nn[2]) > 0.5f)) continue;
    const float dx = qx - m[0], dy = qy - m[1], dz = qz - m[2];
    if (dx * dx + dy * dy + dz * dz > g.max_d2) continue;
    const float rnx = g.R[0] * np[0] + g.R[1] * np[1] + g.R[2] * np[2];
    const float rny = g.R[3] * np[0] + g.R[4] * np[1] + g.R[5] * np[2];
    const float rnz = g.R[6] * np[0] + g.R[7] * np[1] + g.R[8] * np[2];
    if (rnx * nn[0] + rny * nn[1] + rnz * nn[2] < g.min_cos) continue;
    const float r = nn[0] * dx + nn[1] * dy + nn[2] * dz;
    // J = [n, q x n] (d r / d (translation, rotation) of a left perturbation).
    const float J[6] = {nn[0], nn[1], nn[2], qy * nn[2] - qz * nn[1], qz * nn[0] - qx * nn[2], qx * nn[1] - qy * nn[0]};
    float w = (g.huber > 0.0f && std::abs(r) > g.huber) ? g.huber / std::abs(r) : 1.0f;
    // Structured-light depth noise grows as z^2 (Khoshelham & Elberink 2012): weight by z^-power.
    if (g.depth_power != 0.0f) w *= depthWeight(m[2], g.depth_power);
    sums.add(J, r, w);
    if (pairs) pairs[n++] = Pair{u, {qx, qy, qz}};
  }
  if (n_pairs) *n_pairs = n;
}

/// A target level's luma and depth (w x h, row-major) with its intrinsics, for the photometric term.
struct IntensityView {
  const float* intensity = nullptr;
  const float* depth = nullptr;  ///< the model's depth: a cell with a corner at 0 has no surface to compare
  int w = 0, h = 0;
  float fx = 0, fy = 0, cx = 0, cy = 0;
};

/// The photometric residual of target point q against source luma i_src, and its Jacobian J = d r / d (rho,
/// phi) for q -> exp(delta) q: grad I . d pi / d q . [I | -[q]x]. False where q's bilinear cell leaves the image
/// or a corner has no model point.
inline bool photometricPair(const IntensityView& t, float qx, float qy, float qz, float i_src, float& r, float J[6]) {
  if (!(qz > 0.0f)) return false;
  const float inv_z = 1.0f / qz;
  const float u = t.fx * qx * inv_z + t.cx, v = t.fy * qy * inv_z + t.cy;
  if (!(u >= 0.0f && v >= 0.0f && u < float(t.w - 1) && v < float(t.h - 1))) return false;
  const int u0 = int(u), v0 = int(v);
  const float a = u - float(u0), b = v - float(v0);
  const std::size_t i = std::size_t(v0) * t.w + u0;
  const float* d = t.depth;
  if (!(d[i] > 0.0f && d[i + 1] > 0.0f && d[i + t.w] > 0.0f && d[i + t.w + 1] > 0.0f)) return false;
  const float* I = t.intensity;
  const float i00 = I[i], i10 = I[i + 1], i01 = I[i + t.w], i11 = I[i + t.w + 1];
  r = (1.0f - b) * ((1.0f - a) * i00 + a * i10) + b * ((1.0f - a) * i01 + a * i11) - i_src;
  const float dI_du = (1.0f - b) * (i10 - i00) + b * (i11 - i01);
  const float dI_dv = (1.0f - a) * (i01 - i00) + a * (i11 - i10);
  const float gx = dI_du * t.fx * inv_z, gy = dI_dv * t.fy * inv_z;
  const float gz = -(dI_du * t.fx * qx + dI_dv * t.fy * qy) * inv_z * inv_z;
  // g . (phi x q) = phi . (q x g)
  J[0] = gx, J[1] = gy, J[2] = gz, J[3] = qy * gz - qz * gy, J[4] = qz * gx - qx * gz, J[5] = qx * gy - qy * gx;
  return true;
}

/// The photometric rows of a row's geometric pairs (seed 003's colour term): each pair's residual against
/// source luma src_row[pair.u], weighted lambda (times Huber at huber_c > 0), added to the normal equations
/// (J^T W J and J^T W r only: the pair was counted by the geometric term). Scalar.
inline void photometricRowScalar(const IntensityView& t, const float* src_row, const Pair* pairs, int n, float lambda,
                                 float huber_c, RowSums& sums) {
  for (int k = 0; k < n; ++k) {
    const Pair& p = pairs[k];
    float r = 0.0f, J[6];
    if (!photometricPair(t, p.q[0], p.q[1], p.q[2], src_row[p.u], r, J)) continue;
    const float w = lambda * ((huber_c > 0.0f && std::abs(r) > huber_c) ? huber_c / std::abs(r) : 1.0f);
    sums.addRow(J, r, w);
  }
}

/// The same, vectorised over the pairs (dispatched; the scalar one under RGBDSLAM_SIMD=scalar): equal sums to
/// float rounding.
void photometricRow(const IntensityView& t, const float* src_row, const Pair* pairs, int n, float lambda,
                    float huber_c, RowSums& sums);

/// The same, vectorised over the row's pixels (dispatched; the scalar one under RGBDSLAM_SIMD=scalar): the same
/// pairs in the same order, the sums equal to float rounding (lanes sum in another order).
void accumulateRow(const LevelView& src, const LevelView& dst, const PairGates& g, int v, int stride, RowSums& sums,
                   Pair* pairs, int* n_pairs);

std::string target();

}  // namespace rgbdslam::icp_kernels
