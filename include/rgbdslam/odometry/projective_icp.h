#pragma once
// Coarse-to-fine projective point-to-plane ICP (KinectFusion, Newcombe et al. 2011, Sect. 3.5; Chen &
// Medioni's point-to-plane metric as in seed 003 Sect. III): correspondences by projecting each source
// point into the target's organised vertex/normal maps, rejection by distance and normal angle, and a
// Gauss-Newton step on the linearised point-to-plane error per iteration.
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "rgbdslam/core/se3.h"
#include "rgbdslam/preprocess/frame_pyramid.h"

namespace rgbdslam {

struct ProjectiveIcpOptions {
  std::vector<int> iterations{10, 5, 4};  ///< per pyramid level, level 0 (finest) first; run coarse to fine
  float max_distance = 0.20f;             ///< reject pairs further apart than this (m) at level 0, x2 per level
  float max_normal_angle_deg = 45.0f;     ///< reject pairs whose normals differ more than this
  double stop_translation = 1e-5;         ///< stop a level when the step is below 0.01 mm ...
  double stop_rotation_deg = 1e-3;        ///< ... and 0.001 deg (seed 000 Sect. 4.1)
  int min_inliers = 200;                  ///< fewer correspondences than this at a level: the level fails
  double min_eigenvalue = 1e-6;           ///< smallest eigenvalue of J^T J / n below this: degenerate
  float huber_delta = 0.01f;              ///< Huber kernel width in metres (0 = plain least squares)
  /// Weight each pair by z^-power of its target depth (0 = off). Structured-light noise has sigma ~ z^2, so 2
  /// weights by 1/sigma and 4 by the inverse variance; 3 sits between them because the residual also carries the
  /// model's own error, which does not grow as fast (measured in docs/results.md, "Depth weighting").
  float depth_weight_power = 3.0f;
  int finest_level_stride = 2;            ///< use every n-th row/column at level 0 (1 = all pixels)
  /// Per-level source strides, finest first; where given they replace finest_level_stride (level 0) and 1
  /// (coarser levels). For a target at half the source's resolution (the ray-cast model), 2 meets each target
  /// pixel about once.
  std::vector<int> level_strides;
  /// Weight lambda of the photometric term (m^2 per squared intensity unit, intensity in [0, 1]): the cost is
  /// sum w r_geo^2 + lambda sum w_c r_photo^2 over the geometric pairs. Used only where both pyramids carry
  /// intensity (addIntensityPyramid); 0 = geometry only.
  float photometric_weight = 0.0f;
  float photometric_huber = 0.05f;        ///< Huber width of the photometric residual (intensity units)
  /// The photometric term is used on this many of the finest levels. Intensity gradients see only a pixel or two
  /// around the solution: on coarse levels, before geometry has converged, they pull large motions astray.
  int photometric_levels = 2;
};

struct IcpResult {
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();
  bool valid = false;        ///< false when the problem was degenerate or had too few inliers
  int iterations = 0;        ///< Gauss-Newton steps taken over all levels
  int inliers = 0;           ///< correspondences in the last iteration at the finest level used
  double inlier_ratio = 0;   ///< inliers / valid source points at that level
  double rmse = 0;           ///< point-to-plane RMS residual of the inliers (m)
  Matrix6d information = Matrix6d::Zero();  ///< J^T J / sigma^2 of the last iteration, twist order (rho, phi)
  double min_eigenvalue = 0;  ///< of J^T J / inliers, a degeneracy indicator
  std::string failure;        ///< why valid is false
};

/// Row of the point-to-plane Jacobian: d/d delta of n . (exp(delta) q - m) at delta = 0, for the source point q
/// already moved into the target frame and the target normal n: [n^T, (q x n)^T] (twist order rho, phi).
inline Eigen::Matrix<float, 1, 6> pointToPlaneJacobian(const Eigen::Vector3f& q, const Eigen::Vector3f& n) {
  const Eigen::Vector3f qxn = q.cross(n);
  Eigen::Matrix<float, 1, 6> J;
  J << n.x(), n.y(), n.z(), qxn.x(), qxn.y(), qxn.z();  // element-wise: GCC 12 mis-warns on block copies
  return J;
}

/// Photometric residual of a source point q (already in the target camera) with intensity `source_intensity`:
/// r = I_target(pi(q)) - source_intensity, I_target bilinear between pixel centres, and its Jacobian row
/// d r / d delta for q -> exp(delta) q (twist (rho, phi)): grad I . d pi / d q . [I | -[q]x] (Whelan et al.'s
/// RGB-D odometry term on the model prediction). False where the cell leaves the image or a corner has no
/// model point (target.depth == 0).
bool photometricResidual(const PyramidLevel& target, const Eigen::Vector3f& q, float source_intensity, float& r,
                         float J[6]);

/// The stride alignProjectivePointToPlane pairs source level `level` with: every n-th row and column.
int icpLevelStride(const ProjectiveIcpOptions& options, int level);
/// Those strides for the first `levels` levels (for buildFramePyramid's strided maps).
std::vector<int> icpLevelStrides(const ProjectiveIcpOptions& options, int levels);

/// Aligns `source` onto `target` (both pyramids with the same number of levels or more than iterations has).
/// T_target_source_init is the starting guess (e.g. the constant-velocity prediction).
IcpResult alignProjectivePointToPlane(const FramePyramid& source, const FramePyramid& target,
                                      const Eigen::Isometry3d& T_target_source_init,
                                      const ProjectiveIcpOptions& options);

}  // namespace rgbdslam
