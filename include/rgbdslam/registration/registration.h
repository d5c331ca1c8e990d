#pragma once
// One registration engine for the ICP family over landmark sets (seed 000 Sect. 3.2 and 4.1, seed 003 Sect. III):
//  - correspondences: nearest neighbour of every transformed source landmark among the target landmarks, in 3-D
//    (alpha = 0, Eq. 3) or in the photogeometric 6-D space (alpha in (0, 1], Eq. 4/5 via packPhotogeometric), by
//    any backend of search/nearest_neighbour.h; the target index is built once per registration;
//  - rejection of low-grade pairs by a threshold delta on the Eq. 4 distance (Sect. 4.1), by d_max on the 3-D
//    distance (seed 003 Algorithm 1), optionally by the angle between the normals;
//  - metrics and solvers: point-to-point by Horn's closed form (Eq. 6, unit quaternion) or by Gauss-Newton /
//    Levenberg-Marquardt; point-to-plane (Eq. 7) by Gauss-Newton or by Levenberg-Marquardt (seed 003's LSQICP);
//    generalized ICP (plane-to-plane, Segal, Haehnel & Thrun, RSS 2009); NICP (Serafin & Grisetti, IROS 2015:
//    point and normal residual); Huber / Tukey kernels by iteratively reweighted least squares;
//  - the pose is accumulated after every step (Eq. 8, here on the left: T <- exp(delta) T) and the loop stops when
//    the increment is below 0.01 mm and 0.001 deg (Sect. 4.1) or at the iteration cap.
// Poses: T_target_source maps source coordinates into the target frame. Twists are (rho, phi), left perturbation.
#include <Eigen/Core>
#include <Eigen/Geometry>

#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "rgbdslam/core/se3.h"
#include "rgbdslam/preprocess/frame_pyramid.h"
#include "rgbdslam/preprocess/landmarks.h"
#include "rgbdslam/search/nearest_neighbour.h"

namespace rgbdslam {

/// Landmarks plus, where the metric needs them, one unit normal per landmark (same order) and optionally a
/// curvature per landmark (NICP's matching check; empty = not used).
struct RegistrationCloud {
  Landmarks landmarks;
  std::vector<Eigen::Vector3f> normals;  ///< empty, or one per landmark
  std::vector<float> curvature;          ///< empty, or one per landmark (surface variation, >= 0)
  std::size_t size() const { return landmarks.size(); }
  bool hasNormals() const { return !normals.empty(); }
};

/// A cloud with the normal of each landmark looked up in an organised normal map at its pixel (u, v); landmarks
/// whose pixel lies outside the map or has no valid normal are dropped. Throws Error naming the landmark for a
/// size mismatch of the landmark arrays.
RegistrationCloud makeRegistrationCloud(const Landmarks& landmarks, const NormalMap& normals);
/// A cloud without normals (point-to-point only).
RegistrationCloud makeRegistrationCloud(const Landmarks& landmarks);
/// Fills cloud.curvature with the surface variation lambda_0 / (lambda_0 + lambda_1 + lambda_2) of the covariance
/// of the valid vertices in the (2 radius + 1)^2 window around each landmark's pixel (Pauly et al. 2002, as in
/// NICP); 0 on a plane, up to 1/3 for isotropic scatter. Pixels with fewer than 5 valid neighbours get 0.
void fillCurvature(RegistrationCloud& cloud, const VertexMap& vertices, int radius = 2);

enum class RegistrationMetric { PointToPoint, PointToPlane, Generalized, Nicp };
enum class RegistrationSolver { Horn, GaussNewton, LevenbergMarquardt };
enum class RobustKernel { None, Huber, Tukey };

/// "point-to-point", "point-to-plane", "gicp", "nicp" / "horn", "gauss-newton", "levenberg-marquardt" /
/// "none", "huber", "tukey". Parsing throws Error naming the bad word and the valid ones.
std::string toString(RegistrationMetric metric);
std::string toString(RegistrationSolver solver);
std::string toString(RobustKernel kernel);
RegistrationMetric parseRegistrationMetric(const std::string& name);
RegistrationSolver parseRegistrationSolver(const std::string& name);
RobustKernel parseRobustKernel(const std::string& name);

struct RegistrationOptions {
  RegistrationMetric metric = RegistrationMetric::PointToPlane;
  RegistrationSolver solver = RegistrationSolver::GaussNewton;  ///< Horn only with PointToPoint
  std::string search = "kdtree";  ///< "bf", "kdtree", "rbc-exact", "rbc-approx"
  SearchOptions search_options;
  float alpha = 0.0f;  ///< Eq. 4 weight of colour: 0 = 3-D geometric search, (0, 1] = 6-D photogeometric
  /// Metres per unit of Eq. 4's geometric term (6-D search only). Eq. 4 adds squared lengths to squared
  /// chromaticities, so its balance depends on the length unit: seed 000 quotes its thresholds in millimetres
  /// (0.001), where at alpha 0.8 a chromaticity difference of 0.1 weighs like 0.2 mm and colour is inert; in
  /// metres (1, the default) it weighs like 20 cm and colour decides the match within d_max. Measured on real
  /// data in docs/registration_benchmark.md (metres best).
  float photogeometric_unit = 1.0f;
  /// reject pairs whose Eq. 4 distance (sqrt) exceeds it, expressed in metres (divided by photogeometric_unit for
  /// the 6-D search)
  float delta = std::numeric_limits<float>::infinity();
  float max_distance = 0.1f;       ///< d_max: reject pairs farther apart than this in 3-D (metres)
  /// Two-stage gate in one registration (one search structure): the first coarse_iterations iterations (or fewer,
  /// until they converge) reject by coarse_max_distance instead, then max_iterations more by max_distance. If the
  /// tight stage fails, the result is the coarse stage's pose judged with the coarse gate. 0 = one stage.
  int coarse_iterations = 0;
  float coarse_max_distance = 0.1f;
  float max_normal_angle = 0.0f;   ///< > 0: reject pairs whose normals differ by more (radians); needs normals
  int max_iterations = 20;
  double min_translation_step = 1e-5;                 ///< 0.01 mm (seed 000 Sect. 4.1)
  double min_rotation_step = 0.001 * M_PI / 180.0;    ///< 0.001 deg
  RobustKernel kernel = RobustKernel::None;
  double kernel_scale = 0.01;  ///< Huber / Tukey threshold on the whitened residual norm (metres)
  double gicp_epsilon = 1e-3;  ///< GICP/NICP: covariance eigenvalue along the normal (1 in the plane)
  double nicp_normal_weight = 1e-4;  ///< NICP: information of the normal residual (m^2 per rad^2)
  float nicp_max_curvature_ratio = 0.0f;  ///< NICP: > 0 rejects pairs whose curvatures differ by more than this
                                          ///< factor (when both clouds carry curvature)
  int min_inliers = 10;            ///< fewer correspondences: valid = false
  double min_eigenvalue_ratio = 1e-6;  ///< smallest / largest eigenvalue of J^T W J below this: degenerate
  double lm_initial_lambda = 1e-4;     ///< LM damping, relative to the mean diagonal of J^T W J
};

/// Throws Error naming the option for an unknown search backend, alpha outside [0, 1], Horn with another metric
/// than point-to-point, non-positive thresholds or iteration cap, a negative epsilon.
void validate(const RegistrationOptions& options);

struct RegistrationResult {
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();
  bool valid = false;
  std::string failure;   ///< why valid is false; empty otherwise
  bool converged = false;  ///< the increment fell below the thresholds before the iteration cap
  int iterations = 0;
  int inliers = 0;
  double inlier_ratio = 0.0;  ///< inliers / source size at the final pose
  double rmse = 0.0;          ///< 3-D point-to-point RMS distance of the inlier pairs at the final pose (metres)
  double sigma2 = 0.0;        ///< residual variance of the metric, sum w r^2 / (n - 6)
  Matrix6d information = Matrix6d::Zero();  ///< J^T W J / sigma^2, twist order (rho, phi), left perturbation
  double construction_ms = 0.0;             ///< building the target's search structure
  std::vector<double> iteration_ms;         ///< correspondence search + step, per iteration
  std::vector<double> association_ms;       ///< of which the correspondence search and rejection, per iteration
  double total_ms = 0.0;
};

/// The target's search structure, kept from one registration to the next onto the same target. Seed 000 builds
/// the RBC once per registration (Sect. 3.3); registering frame after frame onto one keyframe would build the same
/// structure each time. Keep it next to the target cloud, which must not change while the cache is in use: it is
/// keyed on the cloud's address and size and on the options that shape the structure (dimension, backend, its
/// options, alpha, unit), and rebuilt when any of them differ. A copy starts empty, so copies never share one;
/// one cache must not serve two registrations at the same time.
class RegistrationTargetCache {
 public:
  RegistrationTargetCache();
  ~RegistrationTargetCache();
  RegistrationTargetCache(const RegistrationTargetCache&);
  RegistrationTargetCache& operator=(const RegistrationTargetCache&);
  RegistrationTargetCache(RegistrationTargetCache&&) noexcept;
  RegistrationTargetCache& operator=(RegistrationTargetCache&&) noexcept;
  void clear();
  /// How many search structures this cache has built (for tests and statistics).
  int builds() const { return builds_; }

  struct Entry;  ///< registration.cpp

 private:
  friend struct RegistrationTargetCacheAccess;
  std::unique_ptr<Entry> entry_;
  int builds_ = 0;
};

/// Registers source onto target starting from T_target_source_init. Never throws for degenerate data: too few
/// points or correspondences, missing normals for the metric, a rank-deficient system all give valid = false
/// and a finite pose (the last good estimate). Throws Error for invalid options. With `target_cache`, the
/// target's search structure is taken from it when it matches and stored in it otherwise (construction_ms is 0
/// when it was taken); the result is the same either way.
RegistrationResult registerClouds(const RegistrationCloud& source, const RegistrationCloud& target,
                                  const Eigen::Isometry3d& T_target_source_init, const RegistrationOptions& options,
                                  RegistrationTargetCache* target_cache = nullptr);

/// For the tests: true makes the point-to-plane normal equations go through the generic per-pair 6x6 block path
/// instead of the fused rank-1 sums (the fast path's twin). Not thread-safe; default false.
void setGenericNormalEquationsForTest(bool generic);
// ---- Residuals and their analytic Jacobians w.r.t. a left perturbation exp(delta) T of T_target_source,
// exposed for the tests. q is the source point already mapped into the target frame, q = T p.

/// Point-to-plane (Eq. 7): r = n_t . (q - t), J = [n_t^T, (q x n_t)^T].
double pointToPlaneResidual(const Eigen::Vector3d& q, const Eigen::Vector3d& target, const Eigen::Vector3d& n_target,
                            Eigen::Matrix<double, 1, 6>* J = nullptr);
/// Covariance of a surface sample from its normal (Segal et al. Sect. III-B): epsilon along n, 1 in the plane.
Eigen::Matrix3d planeCovariance(const Eigen::Vector3d& n, double epsilon);
/// GICP whitened residual r = L^T (q - t) with L L^T = (C_t + R C_s R^T)^-1, the combined covariance taken at the
/// linearisation point (Segal et al. Eq. 2, held fixed within a step as in their implementation); J = L^T [I, -q^].
Eigen::Vector3d gicpResidual(const Eigen::Vector3d& q, const Eigen::Vector3d& target, const Eigen::Matrix3d& whitening,
                             Matrix36d* J = nullptr);
/// GICP whitening L^T for the combined covariance C_t + R C_s R^T.
Eigen::Matrix3d gicpWhitening(const Eigen::Matrix3d& C_target, const Eigen::Matrix3d& C_source_in_target);
/// NICP residual (Serafin & Grisetti Eq. 3-4): [q - t; R n_s - n_t] (6-vector, unwhitened). J = [[I, -q^], [0, -(R n_s)^]].
Vector6d nicpResidual(const Eigen::Vector3d& q, const Eigen::Vector3d& rotated_source_normal,
                      const Eigen::Vector3d& target, const Eigen::Vector3d& n_target, Matrix6d* J = nullptr);

}  // namespace rgbdslam
