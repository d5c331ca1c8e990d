#pragma once
// Masking of moving people and objects (seed 003 Sect. III-E, Algorithm 3). The paper takes the person
// segmentation from the Kinect SDK; here it comes from the data itself:
//  - geometric: pixels of the current frame that lie in space a past frame saw as empty, given the
//    estimated camera motion (a free-space violation, thresholded against the depth noise), opened,
//    kept as connected components of a minimum area, grown over depth-continuous neighbours (a moving
//    surface whose depth did not change between frames still belongs to the mover) and dilated;
//  - optionally OpenCV's HOG person detector on the colour image, each box intersected with the
//    depth-consistent region at the depth of its centre.
// Each masked region's 3-D centroid is tracked across frames by a constant-velocity Kalman filter
// (Sect. III-E: "trajectory estimation using Kalman filtering").
#include <Eigen/Geometry>
#include <cstdint>
#include <deque>
#include <memory>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/image.h"
#include "rgbdslam/io/dataset.h"

namespace rgbdslam {

using Mask = Image<std::uint8_t>;  ///< 1 = masked (moving), 0 = static

struct MotionMaskOptions {
  std::vector<int> reference_gaps{1, 4, 12};  ///< past frames (this many frames back) compared with
  double residual_sigmas = 4.0;  ///< free-space threshold in depth-noise sigmas (axial Kinect model)
  double min_residual = 0.03;    ///< m; floor of that threshold (pose error, discretisation)
  int reference_window = 2;      ///< a point is compared with the closest reference depth within this radius (px) ...
  double window_per_frame = 1.0;  ///< ... plus this many pixels per frame of gap (the pose error between the
                                  ///< frames grows with the gap; at a slanted surface it shows as depth)
  int min_seed_area = 150;       ///< pixels; smaller free-space blobs (after an opening) are noise
  double min_seed_fraction = 0.04;  ///< a grown region is kept only if its seeds are this fraction of it
  double grow_step = 0.02;       ///< m per metre of depth: largest depth step between grown neighbours
  double grow_band = 0.6;        ///< m; grown pixels stay within this depth band around their seed region
  double grow_margin = 1.0;      ///< grown pixels stay within the seed region's box enlarged on every side
                                 ///< by this fraction of its larger side
  int min_area = 1500;           ///< pixels; smaller final regions are dropped
  int dilate_px = 5;             ///< final dilation radius (pixels)
  int predict_dilate_px = 12;    ///< the previous mask, dilated by this, masks the first tracking pass
  bool hog = false;              ///< also mask people found by OpenCV's HOG detector (colour; slow)
  double hog_depth_band = 0.4;   ///< m; a HOG box keeps pixels this close to the depth at its centre
  // Targets (Kalman filter, constant velocity).
  double target_accel_sigma = 3.0;   ///< m/s^2, white-acceleration process noise
  double target_meas_sigma = 0.05;   ///< m, centroid measurement noise
  double target_gate = 0.6;          ///< m; a region farther from every prediction starts a new target
  int target_max_missed = 15;        ///< frames a target survives without a region
};

/// Axial depth noise of a Kinect-like sensor at depth z (Nguyen, Izadi & Lovell 2012): 1.2 mm + 1.9 mm
/// (z - 0.4)^2 per metre squared.
double depthNoiseSigma(double z);

/// Current pixels whose 3-D point, moved into the reference camera by T_ref_cur, lies in front of what the
/// reference saw around that pixel (the closest valid depth within `window` pixels) by more than
/// max(min_residual, residual_sigmas * sigma(z)): space the reference saw as empty is now occupied, so the
/// point moved there. Points the reference could not see (occluded, outside, no depth) are never flagged.
Mask freeSpaceViolations(const DepthImage& current, const DepthImage& reference, const Eigen::Isometry3d& T_ref_cur,
                         const PinholeCamera& camera, const MotionMaskOptions& options, int window = 2);

/// One masked region of a frame.
struct MaskRegion {
  int area = 0;                                        ///< pixels (before dilation)
  Eigen::Vector3d centroid_cam = Eigen::Vector3d::Zero();  ///< mean of its back-projected points
  int u0 = 0, v0 = 0, u1 = 0, v1 = 0;                  ///< bounding box (inclusive)
};

/// Seeds -> regions: opening, components >= min_seed_area, growth over depth-continuous 4-neighbours
/// (|dz| <= grow_step * z, inside the seed's depth band and enlarged box); a grown region whose seeds are
/// less than min_seed_fraction of it is dropped (a misregistered depth edge must not claim the wall behind
/// it); components >= min_area.
/// Returns the undilated mask; `regions` (if given) receives its components.
Mask growMovingRegions(const DepthImage& current, const Mask& seeds, const PinholeCamera& camera,
                       const MotionMaskOptions& options, std::vector<MaskRegion>* regions = nullptr);

/// Regions of `mask` (8-connected components with valid depth) with their centroids.
std::vector<MaskRegion> maskRegions(const Mask& mask, const DepthImage& depth, const PinholeCamera& camera);

Mask dilateMask(const Mask& mask, int radius_px);
std::size_t maskCount(const Mask& mask);
/// The frame with depth set to 0 (invalid) wherever mask is set.
RgbdFrame applyMask(const RgbdFrame& frame, const Mask& mask);

/// OpenCV's HOG people detector (Dalal & Triggs, the default Daimler-free people SVM).
class PersonDetector {
 public:
  PersonDetector();
  ~PersonDetector();
  struct Box {
    int u0, v0, u1, v1;  ///< inclusive, clipped to the image
    double score;
  };
  std::vector<Box> detect(const ColourImage& colour) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Pixels of each box whose depth is within `band` of the median depth of the box's central part.
Mask personMask(const DepthImage& depth, const std::vector<PersonDetector::Box>& boxes, double band);

/// The stateful masker: keeps the last frames' depth and poses and computes the current frame's mask.
class MotionMasker {
 public:
  MotionMasker(const PinholeCamera& camera, const MotionMaskOptions& options);
  ~MotionMasker();

  struct Result {
    Mask mask;                        ///< final (dilated) mask
    std::vector<MaskRegion> regions;  ///< the undilated regions, with centroids in the camera frame
    std::size_t seed_pixels = 0;      ///< free-space violations before the opening
    std::size_t person_pixels = 0;    ///< pixels HOG contributed
  };
  /// The mask of `frame` (undistorted, metres) taken at T_world_cam (the first-pass estimate).
  Result compute(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) const;
  /// Records a frame's raw depth and final pose for the following frames' comparisons.
  void push(const DepthImage& depth, const Eigen::Isometry3d& T_world_cam);

 private:
  struct Past {
    DepthImage depth;
    Eigen::Isometry3d T_world_cam;
  };
  PinholeCamera camera_;
  MotionMaskOptions options_;
  std::deque<Past> history_;  ///< newest first
  std::unique_ptr<PersonDetector> people_;
};

/// One Kalman-filtered target position.
struct TargetSample {
  double timestamp = 0;
  int id = 0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< world frame, filtered
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();  ///< m/s, world frame
};

/// Constant-velocity Kalman filters on the masked regions' centroids; each region is associated with the
/// nearest predicted target (greedy, closest pairs first, within target_gate), the rest start new targets.
class TargetTracker {
 public:
  explicit TargetTracker(const MotionMaskOptions& options) : options_(options) {}
  /// Feeds the centroids (world frame) found at `timestamp`; returns the updated targets' samples.
  std::vector<TargetSample> update(double timestamp, const std::vector<Eigen::Vector3d>& centroids_world);
  /// Every sample so far, in time order (a target's path is its samples).
  const std::vector<TargetSample>& history() const { return history_; }
  int targetCount() const { return next_id_ - 1; }

 private:
  struct Target {
    int id;
    Eigen::Matrix<double, 6, 1> x;  ///< position, velocity
    Eigen::Matrix<double, 6, 6> P;
    double t;
    int missed = 0;
  };
  MotionMaskOptions options_;
  std::vector<Target> targets_;
  std::vector<TargetSample> history_;
  int next_id_ = 1;
};

/// Writes the targets' paths: "timestamp tx ty tz qx qy qz qw id" (a TUM line, identity orientation, plus
/// the target id), atomically.
void writeTargets(const std::string& path, const std::vector<TargetSample>& samples, const std::string& header);

}  // namespace rgbdslam
