#pragma once
// Feature-based RGB-D registration (seed 003 Sect. III-C, Algorithm 2, after Henry et al.'s RGB-D mapping):
// keypoints and descriptors on the colour image (ORB or SIFT; the paper's SURF is not in OpenCV's free
// modules), matching by Lowe's ratio test and a mutual (cross) check, back-projection of each keypoint with its
// depth (pixels without valid depth are dropped, as the paper removes "zero-valued depth correspondences"),
// MSAC (Torr & Zisserman 2000, the paper's outlier rejection) over 3-D point pairs with Horn's closed-form
// absolute orientation (Horn 1987, unit quaternions) as the minimal and the refit solver.
#include <Eigen/Geometry>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/io/dataset.h"

namespace rgbdslam {

struct FeatureOptions {
  std::string detector = "orb";   ///< "orb" (binary, Hamming) | "sift" (float, L2)
  int max_features = 1000;        ///< keypoints kept per image (strongest first)
  double ratio = 0.8;             ///< Lowe's ratio test on the two nearest descriptors (1 = off)
  bool cross_check = true;        ///< keep a match only if it is also the best in the other direction
  int ransac_iterations = 500;    ///< MSAC cap (adaptive stop at 99.9 % confidence before it)
  double inlier_threshold = 0.03; ///< 3-D distance (m) under which a pair is an MSAC inlier
  int min_inliers = 10;           ///< fewer inliers: the registration is invalid
  double min_depth = 0.1, max_depth = 6.0;  ///< keypoints outside this depth range are dropped (m)
  std::uint64_t seed = 1;         ///< MSAC sampling seed (runs are deterministic)
};

/// Throws Error naming the option for an unknown detector or a non-positive count / threshold.
void validate(const FeatureOptions& options);

/// Keypoints of one frame that have a valid depth, with their descriptors (row i belongs to point i).
struct FeatureFrame {
  std::vector<Eigen::Vector2f> pixels;  ///< keypoint positions (ideal image, pixels)
  std::vector<Eigen::Vector3d> points;  ///< back-projected into the camera frame (m)
  cv::Mat descriptors;                  ///< CV_8U rows (ORB) or CV_32F rows (SIFT)
  std::size_t detected = 0;             ///< keypoints before the depth check
  std::size_t size() const { return points.size(); }
};

/// Detects and describes keypoints on the colour image and back-projects those with valid depth (always the
/// ideal, undistorted depth image) through `camera`. A camera with distortion coefficients means the colour
/// image is still raw: keypoints are then undistorted (camera.undistortPixel) before the depth look-up, which
/// is far cheaper than undistorting the whole colour image. A frame without colour or depth gives an empty
/// FeatureFrame (no throw).
FeatureFrame extractFeatures(const RgbdFrame& frame, const PinholeCamera& camera, const FeatureOptions& options);

struct FeatureMatch {
  int current = 0, reference = 0;  ///< indices into the two FeatureFrames
};
/// Nearest-descriptor matches of `current` in `reference` passing the ratio test (and the cross check).
std::vector<FeatureMatch> matchFeatures(const FeatureFrame& current, const FeatureFrame& reference,
                                        const FeatureOptions& options);
/// The reference twin of matchFeatures: OpenCV's BFMatcher (knnMatch k = 2, and match for the cross check).
std::vector<FeatureMatch> matchFeaturesBruteForce(const FeatureFrame& current, const FeatureFrame& reference,
                                                  const FeatureOptions& options);

/// Horn's closed form (Horn 1987, Sect. 4): the rigid T minimising sum w_i |T src_i - dst_i|^2, rotation from
/// the eigenvector of the largest eigenvalue of the 4x4 matrix N built from the cross-covariance. Needs >= 3
/// non-collinear pairs; returns false (and leaves T) otherwise. Weights empty = all 1.
bool hornAlign(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
               Eigen::Isometry3d& T_dst_src, const std::vector<double>& weights = {});

struct RansacResult {
  Eigen::Isometry3d T_dst_src = Eigen::Isometry3d::Identity();
  bool valid = false;
  std::vector<int> inliers;  ///< indices of the inlier pairs at the final (refitted) pose
  double inlier_ratio = 0;   ///< inliers / pairs
  double rmse = 0;           ///< of the inlier pairs (m)
  int iterations = 0;        ///< hypotheses drawn
  std::string failure;
};
/// MSAC over the pairs (src_i, dst_i): minimal samples of 3, a rigidity pre-test on the sample (pairwise
/// distances must agree within the threshold), the truncated quadratic MSAC score, an adaptive number of
/// iterations, then Horn refits on the inliers until the inlier set stops changing.
RansacResult ransacRigid(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                         const FeatureOptions& options);

struct FeatureRegistration {
  Eigen::Isometry3d T_ref_cur = Eigen::Isometry3d::Identity();
  bool valid = false;
  std::string failure;
  int matches = 0, inliers = 0;
  double inlier_ratio = 0;  ///< inliers / matches
  double rmse = 0;          ///< of the inlier pairs (m)
};
/// Matches `current` against `reference` and estimates T_ref_cur by MSAC + Horn (Algorithm 2).
FeatureRegistration registerFeatures(const FeatureFrame& current, const FeatureFrame& reference,
                                     const FeatureOptions& options);

}  // namespace rgbdslam
