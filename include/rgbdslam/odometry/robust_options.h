#pragma once
// Options of the robustness layer (seed 003 Sect. III-C and the failsafe design of Sect. VI-A): feature-based
// registration, the tracking health check, recovery from a lost track, and the Kalman motion prior. One struct
// so TrackerConfig gains a single member (`robust`); the YAML keys are tracker.robust.<group>.<field>.
#include "rgbdslam/odometry/features.h"
#include "rgbdslam/odometry/kalman_motion.h"

namespace rgbdslam {

/// When a frame's tracking counts as failed even if the registration itself reported success.
struct HealthOptions {
  double min_inlier_ratio = 0.15;  ///< registration inlier ratio below this: failure
  double max_rmse = 0.05;          ///< registration residual above this (m): failure
  /// Degenerate system: the standard deviation of the weakest direction, from the inverse of
  /// TrackingResult::information (translation block, rotation block), above these: failure.
  double max_translation_std = 0.05;   ///< m
  double max_rotation_std_deg = 2.0;   ///< degrees
  /// Implausible jump: the tracked pose's deviation from the motion-model prediction, divided by the frame
  /// interval (a velocity change), above these: failure (seed 003 Sect. VI-A "unnatural changes in velocity").
  double max_velocity_change = 1.5;            ///< m/s
  double max_angular_velocity_change_deg = 180.0;  ///< deg/s
};

struct RecoveryOptions {
  bool enabled = true;  ///< the pipeline wraps the tracker in RecoveringTracker
  /// Widened feature search for re-registration against the last good keyframe: this many times the
  /// keypoints, RANSAC iterations and inlier threshold of `features`, and a ratio test of `widened_ratio`.
  double widening = 2.0;
  double widened_ratio = 0.9;
  /// The verifying ICP may move the candidate by at most this much (seed 003 Sect. VI-A: odometry is
  /// re-established once an ICP alignment "with an extremely small transformation" succeeds). A candidate
  /// across 15-20 deg of rotation since the keyframe (fr1/rpy at every 7th frame) is itself ~5 cm off in
  /// translation, so 5 cm rejected right candidates and lost track there; 10 cm (docs/recovery.md, 2026-12-25).
  /// Across 20-27 deg (every 10th frame) the candidates are also 2-3.5 deg off in rotation: 4 deg, not 3.
  double max_refinement_translation = 0.10;  ///< m
  double max_refinement_rotation_deg = 4.0;  ///< degrees
  /// After this many consecutive unrecovered failures the scene is taken to have changed: the current frame
  /// (at its predicted pose) becomes the keyframe.
  int max_failures_before_rekey = 10;
  /// A healthy estimate is still doubted -- and the recovery candidates compete with it, the best verified one
  /// winning -- when its inlier ratio falls below this fraction of the median over the last `doubt_window`
  /// accepted frames (0 = never doubt). A wrong convergence after a fast motion (the motion prior far off) keeps a
  /// plausible residual but loses inliers: fr1/rpy at every 4th frame, right 0.56-0.75, wrong 0.25-0.49.
  double doubt_inlier_fraction = 0.8;
  int doubt_window = 5;
  /// ... or when it lies further than this from the motion-model prediction: the prior was wrong, so the alignment
  /// travelled far and may have stopped in another basin (fr1_rpy_100 at 30 Hz: deviations up to 1.7 deg, 4.7 cm;
  /// at every 4th frame: median 3.8 deg). 0 = no such check.
  double doubt_rotation_deg = 3.0;
  double doubt_translation = 0.06;  ///< m
  /// ... or whenever the motion prior itself predicts a fast motion since the last accepted frame (more than this
  /// per frame): then the prior is unreliable, and the alignment may stay stuck near it in a wrong basin (fr1/rpy
  /// at every 4th frame: ~10 deg per frame, the camera reversing; at 30 Hz fr1_rpy_100 turns at most 3.6 deg,
  /// 7scenes_500 1.4 deg per frame). 0 = no such check.
  double doubt_motion_rotation_deg = 4.5;
  double doubt_motion_translation = 0.05;  ///< m
  /// The search stops early once two independent starts agree: when a relocaliser's verified candidate lies
  /// within this of a result verified before it (the doubted estimate, no motion, an earlier relocaliser), the
  /// later relocalisers are skipped -- the hypothesis grid, ~3x the features' cost (fr1/rpy: 150-190 ms against
  /// 50-60 ms) -- and the best verified result so far wins. The bound is the back-end's "same pose" of a loop
  /// (2 cm, 1 deg: refinements from different starts differ by up to ~1.5 cm along weakly constrained
  /// directions on fr1/rpy). 0 = always run every relocaliser.
  double confirm_translation = 0.02;  ///< m
  double confirm_rotation_deg = 1.0;
  /// The recovery grid's refinement rounds re-grid the winner's cell with this many values per axis instead of
  /// tracker.grid's (GridOptions::refinement_steps; 0 = tracker.grid's own). Its winner only seeds ICP and the
  /// verifying alignment, and a fine round near the optimum prunes little: with 5 x 7 steps the two refinements
  /// cost 2-3x the coarse round (fr1/rpy at every 4th frame: 20 ms coarse, 40-80 ms refining).
  int grid_refinement_steps = 3;
  /// Which verified result wins (the doubted estimate, no motion, each relocaliser's): the one with the most
  /// inliers, unless another one is a much tighter alignment -- its rmse at most 1 / tighter_rmse_factor of the
  /// other's -- with nearly as many inliers (at least tighter_inlier_fraction of the other's). A wrong basin near
  /// a wrong prior can gather as many pairs within the ICP gate as the right pose, but not as close: on fr1/rpy at
  /// every 6th frame (~15 deg a frame) the doubted estimate of the third frame had inliers 0.532 / rmse 24.6 mm, the
  /// features' candidate 0.528 / 3.5 mm; by inliers alone the wrong one stood and the run ended 0.76 m off.
  /// A still tighter fit needs fewer of the other's inliers, by as much again per further factor (log scale:
  /// 0.8 at 4x): at every 8th frame a wrong basin's 0.534 / 24.5 mm beat the right 0.455 / 4.7 mm under a flat 0.9.
  /// 0 = by inliers alone.
  double tighter_rmse_factor = 2.0;
  double tighter_inlier_fraction = 0.9;
};

struct RobustTrackingOptions {
  FeatureOptions features;   ///< the features / features+icp trackers and the recovery re-registration
  HealthOptions health;
  RecoveryOptions recovery;
  KalmanOptions kalman;      ///< motion_model: kalman
};

}  // namespace rgbdslam
