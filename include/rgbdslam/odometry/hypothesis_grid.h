#pragma once
// Brute-force likelihood over a 6-D grid of motion hypotheses (seed 001 Sect. 3.1-3.3, Eq. 1-3).
//
// For a hypothesis theta the current frame's contour points X are mapped into the reference camera by
// T(theta) = T_ref_cur_centre * exp(theta) (theta = (t, phi): a translation and a rotation vector in the current
// camera, so the grid is centred on the motion-model prediction), projected into the reference image, and
// matched to the 3-D point of the nearest reference feature pixel through the distance map (N1(P1(.)) of Eq. 2).
//   S_theta(F_i) = (1 / ||F_i||) * integral over F_i of ||N1(P1(phi(X))) - phi(X)|| dX          (Eq. 2)
//   g(F_i, S)    = ||F_i|| * exp(-alpha * S)                                                    (Eq. 3)
//   L(theta)     = (1 / L) * sum_i g(F_i, S_theta(F_i)),  L = sum_i ||F_i||                      (Eq. 1)
// The integral is evaluated either on the contour samples (each weighted by the arc length it covers) or,
// as in the paper's CUDA kernel, on every pixel of the Bresenham lines joining consecutive projected samples.
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/se3.h"
#include "rgbdslam/odometry/depth_contours.h"
#include "rgbdslam/odometry/distance_map.h"
#include "rgbdslam/preprocess/frame_pyramid.h"

namespace rgbdslam {

struct GridOptions {
  // Search space (Sect. 4.2: +-0.1 to 0.5 m, +-5 to 15 deg, 6 to 13 steps per axis).
  std::array<double, 3> translation_range{0.10, 0.10, 0.10};  ///< half-width per axis x, y, z (m)
  std::array<double, 3> rotation_range_deg{8.0, 8.0, 8.0};     ///< half-width per rotation-vector axis (deg)
  std::array<int, 3> translation_steps{5, 5, 5};                ///< grid values per axis (1 = axis fixed)
  std::array<int, 3> rotation_steps{7, 7, 7};
  int refinements = 2;     ///< coarse-to-fine: re-grid this many times over the best cell (+-half a step)
  /// Grid values per (non-fixed) axis in the refinement rounds; 0: the first round's counts. A refinement round
  /// only has to find the best point of one cell of a smooth likelihood, where a few values per axis do (3: 729
  /// hypotheses a round instead of 42875, each round halving the cell); odd (3..15), so the last winner is in the
  /// next grid.
  int refinement_steps = 0;
  double alpha = 1.0;      ///< Eq. (3)
  double max_distance = 0.3;  ///< pseudo-distances are capped here (m); also the cost of an unprojectable point
  bool bresenham = false;     ///< integrate on the Bresenham pixels between samples instead of on the samples
  bool simd = true;           ///< AVX2 scoring when the CPU has it (false: the portable loop, same results to 1e-6)
  /// Stop scoring a hypothesis once it certainly scores below the best so far (vector scoring only); the result
  /// is the same either way (false: score every hypothesis whole, for comparison)
  bool prune = true;
  int level = 0;              ///< pyramid level whose depth gives the contours and the distance map
  double inlier_distance = 0.03;  ///< reported inlier ratio: share of the arc length whose distance is below this
  ContourOptions contours;
  DistanceMapOptions distance_map;
};

/// The contours, distance map and nearest-feature points of one depth image at GridOptions::level.
struct GridFeatures {
  PinholeCamera camera;
  DepthContours contours;
  DistanceMap map;
  /// Per pixel: the camera-frame 3-D point of the nearest feature pixel (x, y, z, 0); all zero without features.
  std::vector<Eigen::Vector4f> nearest_point;
  // The samples flattened (structure of arrays) for the scoring loop, each contour padded to a multiple of 8.
  std::vector<float> x, y, z, weight;
  std::vector<int> contour_begin;  ///< samples of contour i are [contour_begin[i], contour_begin[i + 1])
  std::vector<float> contour_length;
  std::vector<float> contour_length_padded;  ///< contour_length, padded with ones to a multiple of 8
  int samples = 0;          ///< real samples (x.size() counts the zero-weight padding too)
  double total_length = 0;  ///< L of Eq. (1): sum of the contour lengths
  double distance_map_ms = 0;  ///< time of computeDistanceMap + the nearest-point table
  double scans_ms = 0;         ///< of that, computeDistanceMap alone
  double contours_ms = 0;
};

/// Builds the features from a depth image in metres and its ideal camera (both at the chosen level).
GridFeatures buildGridFeatures(const DepthImage& depth, const PinholeCamera& camera, const GridOptions& options);

struct GridSearchResult {
  Eigen::Isometry3d T_ref_cur = Eigen::Isometry3d::Identity();  ///< the best hypothesis
  double likelihood = 0;     ///< L(theta) of Eq. (1) at the best hypothesis, in (0, 1]
  double mean_distance = 0;  ///< arc-length-weighted mean pseudo-distance at the best hypothesis (m)
  double inlier_ratio = 0;   ///< share of arc length nearer than inlier_distance
  std::int64_t hypotheses = 0;  ///< evaluated over all refinement rounds
  std::int64_t pruned = 0;      ///< of those, scored only in part (certainly below the best so far)
  std::int64_t evaluations = 0; ///< hypotheses x samples: the point distance look-ups without pruning
  double ms = 0;
  bool valid = false;
  std::string failure;
};

/// Score of one hypothesis T_ref_cur (the twin of the grid's inner loop, for tests and diagnostics).
struct HypothesisScore {
  double likelihood = 0, mean_distance = 0, inlier_ratio = 0;
};
HypothesisScore scoreHypothesis(const GridFeatures& current, const GridFeatures& reference,
                                const Eigen::Isometry3d& T_ref_cur, const GridOptions& options);

/// Exhaustive search of the grid centred on T_ref_cur_centre (plus the coarse-to-fine rounds).
GridSearchResult searchHypothesisGrid(const GridFeatures& current, const GridFeatures& reference,
                                      const Eigen::Isometry3d& T_ref_cur_centre, const GridOptions& options);

/// Checks ranges, steps and the level; Error naming the option otherwise.
void validate(const GridOptions& options);

}  // namespace rgbdslam
