#pragma once
// A tiny analytic scene for unit tests that must not depend on the synthetic generator: the camera looks
// into the corner of a box room (three walls, floor) with a cube in front, rendered by exact ray casting.
#include <Eigen/Geometry>
#include <limits>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/image.h"
#include "rgbdslam/core/parallel.h"

namespace rgbdslam::test {

struct Plane {
  Eigen::Vector3d n;  // unit normal
  double d;           // n . x = d
};

inline PinholeCamera testCamera() { return {320, 240, 262.5, 262.5, 159.5, 119.5, {}}; }

/// Depth image (metres) of planes + an axis-aligned cube [c - h, c + h], seen from T_world_cam.
inline DepthImage renderPlanes(const PinholeCamera& cam, const Eigen::Isometry3d& T_world_cam,
                               const std::vector<Plane>& planes, const Eigen::Vector3d& cube_centre = {0, 0, 2.5},
                               double cube_half = 0.0) {
  DepthImage depth(cam.width, cam.height, 0.0f);
  const Eigen::Matrix3d R = T_world_cam.linear();
  const Eigen::Vector3d o = T_world_cam.translation();
  parallelFor(0, cam.height, [&](int v) {
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector3d ray_cam = cam.backproject(u, v, 1.0);  // z = 1
      const Eigen::Vector3d dir = R * ray_cam;
      double best = std::numeric_limits<double>::infinity();
      for (const auto& p : planes) {
        const double den = p.n.dot(dir);
        if (std::abs(den) < 1e-12) continue;
        const double s = (p.d - p.n.dot(o)) / den;
        if (s > 0 && s < best) best = s;
      }
      if (cube_half > 0) {  // slab test
        double t0 = 0, t1 = std::numeric_limits<double>::infinity();
        for (int k = 0; k < 3; ++k) {
          const double inv = 1.0 / dir[k];
          double a = (cube_centre[k] - cube_half - o[k]) * inv, b = (cube_centre[k] + cube_half - o[k]) * inv;
          if (a > b) std::swap(a, b);
          t0 = std::max(t0, a);
          t1 = std::min(t1, b);
        }
        if (t0 <= t1 && t0 > 0 && t0 < best) best = t0;
      }
      // s is the parameter along a ray whose z (camera frame) is 1, so s is the depth.
      if (std::isfinite(best)) depth(u, v) = static_cast<float>(best);
    }
  });
  return depth;
}

/// A box room around the origin: walls at x = +-1.5, floor y = 0.9 (y down), ceiling y = -1.1, back wall
/// z = 3. Small enough that floor and walls are seen at moderate grazing angles, so all six degrees of
/// freedom are constrained for projective association.
inline std::vector<Plane> boxRoom() {
  return {{{1, 0, 0}, 1.5}, {{1, 0, 0}, -1.5}, {{0, 1, 0}, 0.9}, {{0, 1, 0}, -1.1}, {{0, 0, 1}, 3.0}, {{0, 0, 1}, -2.0}};
}

/// A cube standing in the room, its top face visible from the origin.
inline const Eigen::Vector3d kCubeCentre{0.3, 0.5, 2.0};
inline constexpr double kCubeHalf = 0.3;

}  // namespace rgbdslam::test
