#include "rgbdslam/odometry/hypothesis_grid.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>

#include "odometry/grid_kernels.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"
#include "rgbdslam/core/simd.h"
#include "rgbdslam/core/timer.h"

namespace rgbdslam {
namespace {

using grid_kernels::kMinDepth;
using grid_kernels::Projection;
using grid_kernels::fastExpNonPositive;

Projection projectionOf(const GridFeatures& reference, const GridOptions& options) {
  const PinholeCamera& c = reference.camera;
  return {float(c.fx), float(c.fy), float(c.cx), float(c.cy), float(c.width - 1), float(c.height - 1), c.width,
          reinterpret_cast<const float*>(reference.nearest_point.data()), float(options.max_distance)};
}

/// ||N1(P1(q)) - q|| capped (Eq. 2's integrand) for one point already in the reference camera. Points outside
/// the image are clamped to its border (N1 extended as the nearest feature of the border pixel).
inline float pseudoDistance(float qx, float qy, float qz, const Projection& p) {
  if (!(qz > kMinDepth)) return p.cap;
  const float inv = 1.0f / qz;
  const float u = std::min(std::max(p.fx * qx * inv + p.cx, 0.0f), p.max_u);
  const float v = std::min(std::max(p.fy * qy * inv + p.cy, 0.0f), p.max_v);
  const int i = 4 * (int(v + 0.5f) * p.width + int(u + 0.5f));
  const float nx = p.nearest[i], ny = p.nearest[i + 1], nz = p.nearest[i + 2];
  const float dx = nx - qx, dy = ny - qy, dz = nz - qz;
  const float d = std::sqrt(dx * dx + dy * dy + dz * dz);
  return nz > 0.0f ? std::min(d, p.cap) : p.cap;
}

/// The portable sample loop of one hypothesis: distances of the rotated samples (z*) shifted by o.
void sampleDistances(const float* __restrict zx,
                                                                         const float* __restrict zy,
                                                                         const float* __restrict zz, int n, float ox,
                                                                         float oy, float oz, const Projection& p,
                                                                         float* __restrict out) {
  const float fx = p.fx, fy = p.fy, cx = p.cx, cy = p.cy, mu = p.max_u, mv = p.max_v, cap = p.cap;
  const int W = p.width;
  const float* __restrict np = p.nearest;
  for (int j = 0; j < n; ++j) {
    const float qx = zx[j] + ox, qy = zy[j] + oy, qz = zz[j] + oz;
    const bool ok = qz > kMinDepth;
    const float inv = 1.0f / (ok ? qz : 1.0f);
    const float u = std::min(std::max(fx * qx * inv + cx, 0.0f), mu);
    const float v = std::min(std::max(fy * qy * inv + cy, 0.0f), mv);
    const int i = 4 * (int(v + 0.5f) * W + int(u + 0.5f));
    const float nx = np[i], ny = np[i + 1], nz = np[i + 2];
    const float dx = nx - qx, dy = ny - qy, dz = nz - qz;
    const float d = std::min(std::sqrt(dx * dx + dy * dy + dz * dz), cap);
    out[j] = (ok && nz > 0.0f) ? d : cap;
  }
}

struct Accumulated {
  double likelihood = 0, mean_distance = 0, inlier_ratio = 0;
};

/// Eq. (1)-(3) from per-sample distances d (sample mode).
Accumulated combineSamples(const GridFeatures& cur, const float* d, const GridOptions& options) {
  const int contours = int(cur.contour_length.size());
  double total = 0, weighted = 0, inliers = 0, length = 0;
  const float inlier = float(options.inlier_distance), alpha = float(options.alpha);
  for (int c = 0; c < contours; ++c) {
    float s = 0, in = 0;
    for (int j = cur.contour_begin[c]; j < cur.contour_begin[c + 1]; ++j) {
      s += cur.weight[j] * d[j];
      in += d[j] < inlier ? cur.weight[j] : 0.0f;
    }
    const float len = cur.contour_length[c];
    total += len * fastExpNonPositive(-alpha * s / len);  // Eq. (3) with S = s / ||F|| (Eq. 2)
    weighted += s, inliers += in, length += len;
  }
  if (length <= 0) return {};
  return {total / length, weighted / length, inliers / length};
}

/// Eq. (2) on the Bresenham pixels joining consecutive projected samples; q0, q1 are in the reference camera.
Accumulated bresenhamScore(const GridFeatures& cur, const float* qx, const float* qy, const float* qz,
                           const Projection& p, const GridOptions& options) {
  const int contours = int(cur.contour_length.size());
  const int W = cur.camera.width, H = cur.camera.height;
  const float inlier = float(options.inlier_distance);
  double total = 0, weighted = 0, inliers = 0, length = 0;
  for (int c = 0; c < contours; ++c) {
    const int b = cur.contour_begin[c], e = cur.contour_begin[c + 1];
    double s = 0, in = 0, len = 0;
    for (int j = b; j + 1 < e; ++j) {
      const float seg = std::sqrt((cur.x[j + 1] - cur.x[j]) * (cur.x[j + 1] - cur.x[j]) +
                                  (cur.y[j + 1] - cur.y[j]) * (cur.y[j + 1] - cur.y[j]) +
                                  (cur.z[j + 1] - cur.z[j]) * (cur.z[j + 1] - cur.z[j]));
      len += seg;
      if (!(qz[j] > kMinDepth) || !(qz[j + 1] > kMinDepth)) {
        s += seg * p.cap;
        continue;
      }
      const int u0 = int(std::lround(p.fx * qx[j] / qz[j] + p.cx)), v0 = int(std::lround(p.fy * qy[j] / qz[j] + p.cy));
      const int u1 = int(std::lround(p.fx * qx[j + 1] / qz[j + 1] + p.cx));
      const int v1 = int(std::lround(p.fy * qy[j + 1] / qz[j + 1] + p.cy));
      const int du = std::abs(u1 - u0), dv = std::abs(v1 - v0);
      const int steps = std::max(du, dv);  // pixels on the line, the end point left to the next segment
      if (steps == 0 || steps > 2 * (W + H)) {  // a degenerate or absurd projection: one look-up at the start
        const float d = pseudoDistance(qx[j], qy[j], qz[j], p);
        s += seg * d, in += d < inlier ? seg : 0.0;
        continue;
      }
      // Bresenham's line from (u0, v0) towards (u1, v1); the 3-D point moves linearly along the segment.
      const int su = u0 < u1 ? 1 : -1, sv = v0 < v1 ? 1 : -1;
      int err = du - dv, u = u0, v = v0;
      const float w = seg / float(steps);
      double seg_sum = 0, seg_in = 0;
      for (int k = 0; k < steps; ++k) {
        const float a = float(k) / float(steps);
        const float px = qx[j] + a * (qx[j + 1] - qx[j]), py = qy[j] + a * (qy[j + 1] - qy[j]),
                    pz = qz[j] + a * (qz[j + 1] - qz[j]);
        const int cu = std::clamp(u, 0, W - 1), cv = std::clamp(v, 0, H - 1);
        const float* n = p.nearest + 4 * (std::size_t(cv) * W + cu);
        const float dd = std::sqrt((n[0] - px) * (n[0] - px) + (n[1] - py) * (n[1] - py) + (n[2] - pz) * (n[2] - pz));
        const float d = n[2] > 0.0f ? std::min(dd, p.cap) : p.cap;
        seg_sum += d, seg_in += d < inlier ? 1.0 : 0.0;
        const int e2 = 2 * err;
        if (e2 > -dv) err -= dv, u += su;
        if (e2 < du) err += du, v += sv;
      }
      s += w * seg_sum, in += w * seg_in;
    }
    if (len <= 0) continue;
    total += len * std::exp(-options.alpha * s / len);
    weighted += s, inliers += in, length += len;
  }
  if (length <= 0) return {};
  return {total / length, weighted / length, inliers / length};
}

/// Grid values of one axis: `steps` points spread evenly over [centre - half, centre + half].
double axisValue(double half, int steps, int k) { return steps <= 1 ? 0.0 : half * (2.0 * k / (steps - 1) - 1.0); }

Eigen::Isometry3d hypothesisPose(const Eigen::Isometry3d& centre, const Eigen::Vector3d& t, const Eigen::Vector3d& phi) {
  Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
  delta.linear() = so3::exp(phi);
  delta.translation() = t;
  return centre * delta;
}

}  // namespace

void validate(const GridOptions& o) {
  for (int a = 0; a < 3; ++a) {
    if (o.translation_steps[a] < 1 || o.rotation_steps[a] < 1)
      fail("grid: steps per axis must be >= 1 (translation {} / rotation {} on axis {})", o.translation_steps[a],
           o.rotation_steps[a], a);
    if (!(o.translation_range[a] >= 0) || !(o.rotation_range_deg[a] >= 0) || o.rotation_range_deg[a] > 90)
      fail("grid: ranges must be >= 0 (rotation <= 90 deg) on axis {}", a);
  }
  if (o.refinements < 0 || o.refinements > 10) fail("grid: refinements must be in 0..10 (got {})", o.refinements);
  // Odd, so that the last winner is a value of the next grid and the likelihood never decreases.
  if (o.refinement_steps != 0 && (o.refinement_steps < 3 || o.refinement_steps > 15 || o.refinement_steps % 2 == 0))
    fail("grid: refinement_steps must be 0 (the first round's) or odd in 3..15 (got {})", o.refinement_steps);
  if (!(o.alpha > 0)) fail("grid: alpha must be positive (got {})", o.alpha);
  if (!(o.max_distance > 0)) fail("grid: max_distance must be positive (got {})", o.max_distance);
  if (o.level < 0 || o.level > 5) fail("grid: level must be in 0..5 (got {})", o.level);
}

GridFeatures buildGridFeatures(const DepthImage& depth, const PinholeCamera& camera, const GridOptions& options) {
  GridFeatures f;
  f.camera = camera;
  Timer timer;
  f.contours = extractDepthContours(depth, camera, options.contours);
  f.contours_ms = timer.elapsedMs();
  timer.reset();
  f.map = computeDistanceMap(f.contours.edges, options.distance_map);
  f.scans_ms = timer.elapsedMs();
  // N1 as a table: the 3-D point of each pixel's nearest feature pixel (Sect. 3.3, "texture memory").
  f.nearest_point.resize(f.map.nearest.size());
  const grid_kernels::NearestPointTable table{f.map.nearest.data(), depth.data(), camera.width, float(camera.fx),
                                              float(camera.fy), float(camera.cx), float(camera.cy)};
  float* out = reinterpret_cast<float*>(f.nearest_point.data());
  parallelFor(0, camera.height, [&](int v) {
    grid_kernels::nearestPointsRow(table, v, out + 4 * std::size_t(v) * camera.width);
  }, 16);
  f.distance_map_ms = timer.elapsedMs();
  // Each contour's samples padded to a multiple of 8 with zero-weight copies of its last sample (SIMD blocks).
  f.contour_begin.push_back(0);
  for (const Contour& c : f.contours.contours) {
    for (const ContourSample& s : c.samples) {
      f.x.push_back(s.point.x()), f.y.push_back(s.point.y()), f.z.push_back(s.point.z());
      f.weight.push_back(s.weight);
    }
    f.samples += int(c.samples.size());
    while (f.x.size() % 8) {
      f.x.push_back(f.x.back()), f.y.push_back(f.y.back()), f.z.push_back(f.z.back());
      f.weight.push_back(0.0f);
    }
    f.contour_begin.push_back(int(f.x.size()));
    f.contour_length.push_back(c.arc_length);
    f.total_length += c.arc_length;
  }
  f.contour_length_padded = f.contour_length;
  while (f.contour_length_padded.size() % 8 || f.contour_length_padded.empty()) f.contour_length_padded.push_back(1.0f);
  return f;
}

HypothesisScore scoreHypothesis(const GridFeatures& current, const GridFeatures& reference,
                                const Eigen::Isometry3d& T_ref_cur, const GridOptions& options) {
  const Projection p = projectionOf(reference, options);
  const int n = int(current.x.size());
  std::vector<float> qx(n), qy(n), qz(n), d(n);
  for (int j = 0; j < n; ++j) {
    const Eigen::Vector3d q = T_ref_cur * Eigen::Vector3d(current.x[j], current.y[j], current.z[j]);
    qx[j] = float(q.x()), qy[j] = float(q.y()), qz[j] = float(q.z());
    d[j] = pseudoDistance(qx[j], qy[j], qz[j], p);
  }
  const Accumulated a = options.bresenham ? bresenhamScore(current, qx.data(), qy.data(), qz.data(), p, options)
                                          : combineSamples(current, d.data(), options);
  return {a.likelihood, a.mean_distance, a.inlier_ratio};
}

GridSearchResult searchHypothesisGrid(const GridFeatures& current, const GridFeatures& reference,
                                      const Eigen::Isometry3d& T_ref_cur_centre, const GridOptions& options) {
  validate(options);
  Timer timer;
  GridSearchResult result;
  result.T_ref_cur = T_ref_cur_centre;
  const int n = int(current.x.size());
  if (n < 2 || current.contour_length.empty()) {
    result.failure = "no contours in the current frame";
    return result;
  }
  if (reference.contours.contours.empty()) {
    result.failure = "no contours in the reference frame";
    return result;
  }
  if (reference.camera.width != reference.map.width || reference.camera.height != reference.map.height)
    fail("grid: reference features are inconsistent ({}x{} map for a {}x{} camera)", reference.map.width,
         reference.map.height, reference.camera.width, reference.camera.height);
  const Projection p = projectionOf(reference, options);
  const bool vector = options.simd && !simd::scalar();
  const grid_kernels::Samples samples{current.weight.data(), current.contour_begin.data(),
                                      current.contour_length_padded.data(), int(current.contour_length.size()),
                                      current.total_length};
  std::array<double, 3> t_half = options.translation_range, r_half;
  for (int a = 0; a < 3; ++a) r_half[a] = options.rotation_range_deg[a] * M_PI / 180.0;
  std::array<int, 3> ts = options.translation_steps, rs = options.rotation_steps;
  Eigen::Isometry3d centre = T_ref_cur_centre;

  struct Best {
    double likelihood = -1;
    int translation = 0;
  };
  for (int round = 0; round <= options.refinements; ++round) {
    if (round > 0 && options.refinement_steps > 0)
      for (int a = 0; a < 3; ++a) {
        if (ts[a] > 1) ts[a] = options.refinement_steps;
        if (rs[a] > 1) rs[a] = options.refinement_steps;
      }
    const int n_rot = rs[0] * rs[1] * rs[2], n_trans = ts[0] * ts[1] * ts[2];
    const Eigen::Matrix3d Rc = centre.linear();
    std::vector<Eigen::Vector3d> phis(n_rot), offsets(n_trans), ts_local(n_trans);
    for (int r = 0; r < n_rot; ++r)
      phis[r] = {axisValue(r_half[0], rs[0], r % rs[0]), axisValue(r_half[1], rs[1], (r / rs[0]) % rs[1]),
                 axisValue(r_half[2], rs[2], r / (rs[0] * rs[1]))};
    for (int t = 0; t < n_trans; ++t) {
      ts_local[t] = {axisValue(t_half[0], ts[0], t % ts[0]), axisValue(t_half[1], ts[1], (t / ts[0]) % ts[1]),
                     axisValue(t_half[2], ts[2], t / (ts[0] * ts[1]))};
      // T(theta) X = Rc (R(phi) X + t) + tc = (Rc R(phi)) X + (Rc t + tc): the rotated samples are shared by all
      // translations of a rotation, each translation only shifts them.
      offsets[t] = Rc * ts_local[t] + centre.translation();
    }
    std::vector<Best> best(n_rot);
    // The best likelihood any task has found in this round: a hypothesis certainly below it cannot win (nor
    // tie), so its scoring stops there (grid_kernels::likelihood). The winner is the same with or without.
    std::atomic<double> best_so_far{options.prune ? 0.0 : -1.0};
    std::atomic<std::int64_t> pruned{0};
    tbb::parallel_for(tbb::blocked_range<int>(0, n_rot), [&](const tbb::blocked_range<int>& range) {
      std::int64_t pruned_here = 0;
      std::vector<float> zx(n), zy(n), zz(n), d(n), qx, qy, qz, s(current.contour_length_padded.size(), 0.0f);
      if (options.bresenham) qx.resize(n), qy.resize(n), qz.resize(n);
      for (int r = range.begin(); r != range.end(); ++r) {
        const Eigen::Matrix3f R = (Rc * so3::exp(phis[r])).cast<float>();
        for (int j = 0; j < n; ++j) {
          const Eigen::Vector3f X(current.x[j], current.y[j], current.z[j]);
          const Eigen::Vector3f Z = R * X;
          zx[j] = Z.x(), zy[j] = Z.y(), zz[j] = Z.z();
        }
        Best b;
        for (int t = 0; t < n_trans; ++t) {
          const float ox = float(offsets[t].x()), oy = float(offsets[t].y()), oz = float(offsets[t].z());
          double likelihood;
          if (options.bresenham) {
            for (int j = 0; j < n; ++j) qx[j] = zx[j] + ox, qy[j] = zy[j] + oy, qz[j] = zz[j] + oz;
            likelihood = bresenhamScore(current, qx.data(), qy.data(), qz.data(), p, options).likelihood;
          } else if (vector) {
            const double at_least = best_so_far.load(std::memory_order_relaxed);
            likelihood = grid_kernels::likelihood(samples, zx.data(), zy.data(), zz.data(), ox, oy, oz, p,
                                                  float(options.alpha), s.data(), at_least);
            if (likelihood < 0.0) {
              ++pruned_here;
              continue;
            }
            for (double seen = at_least; options.prune && likelihood > seen &&
                                         !best_so_far.compare_exchange_weak(seen, likelihood, std::memory_order_relaxed);) {
            }
          } else {
            sampleDistances(zx.data(), zy.data(), zz.data(), n, ox, oy, oz, p, d.data());
            likelihood = combineSamples(current, d.data(), options).likelihood;
          }
          if (likelihood > b.likelihood) b = {likelihood, t};
        }
        best[r] = b;
      }
      pruned += pruned_here;
    });
    result.pruned += pruned.load();
    int best_r = 0;  // the lowest index wins ties, so the result does not depend on the schedule
    for (int r = 1; r < n_rot; ++r)
      if (best[r].likelihood > best[best_r].likelihood) best_r = r;
    centre = hypothesisPose(centre, ts_local[best[best_r].translation], phis[best_r]);
    result.hypotheses += std::int64_t(n_rot) * n_trans;
    // Next round: the same number of steps over the winner's cell (half a step either side).
    for (int a = 0; a < 3; ++a) {
      t_half[a] = ts[a] > 1 ? t_half[a] / (ts[a] - 1) : 0.0;
      r_half[a] = rs[a] > 1 ? r_half[a] / (rs[a] - 1) : 0.0;
    }
  }
  result.evaluations = result.hypotheses * n;
  result.T_ref_cur = se3::orthonormalize(centre);
  const HypothesisScore s = scoreHypothesis(current, reference, result.T_ref_cur, options);
  result.likelihood = s.likelihood;
  result.mean_distance = s.mean_distance;
  result.inlier_ratio = s.inlier_ratio;
  result.valid = true;
  result.ms = timer.elapsedMs();
  return result;
}

}  // namespace rgbdslam
