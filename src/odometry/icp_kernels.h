#pragma once
// The per-pair body of projective point-to-plane ICP (KinectFusion Sect. 3.5, Eq. 16-17: projective data
// association, then the linearised point-to-plane error) on plain data: one source row against the target
// level's vertex and normal maps. projective_icp.cpp calls it per row and adds the photometric term; icp_simd.cpp
// has the Highway version, tested against the scalar one here (same pairs, same sums to float rounding).
#include <cmath>
#include <cstdint>
#include <string>

namespace rgbdslam::icp_kernels {

/// A pyramid level as plain data: packed xyz vertex and normal maps (camera frame), w x h, and its intrinsics.
struct LevelView {
  const float* vertices = nullptr;
  const float* normals = nullptr;
  int w = 0, h = 0;
  float fx = 0, fy = 0, cx = 0, cy = 0;
};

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

/// The same, vectorised over the row's pixels (dispatched; the scalar one under RGBDSLAM_SIMD=scalar): the same
/// pairs in the same order, the sums equal to float rounding (lanes sum in another order).
void accumulateRow(const LevelView& src, const LevelView& dst, const PairGates& g, int v, int stride, RowSums& sums,
                   Pair* pairs, int* n_pairs);

std::string target();

}  // namespace rgbdslam::icp_kernels
