#pragma once
// The tracking health check of the failsafe design (seed 003 Sect. VI-A: "filters ... which detect unnatural
// changes in velocity or error between frame alignment"): a tracked frame still counts as failed when its
// registration has too few inliers, too large a residual, a degenerate system (the weakest direction of the
// information matrix is poorly constrained) or a pose that jumps away from the motion-model prediction.
#include <string>

#include "rgbdslam/odometry/tracker.h"

namespace rgbdslam {

struct HealthReport {
  bool healthy = true;
  std::string reason;              ///< the first check that failed
  double translation_std = 0;      ///< m, weakest translation direction (0: no information given)
  double rotation_std_deg = 0;     ///< degrees, weakest rotation direction
  double velocity_change = 0;      ///< m/s, |translation of T_predicted^-1 T| / dt
  double angular_velocity_change_deg = 0;  ///< deg/s
};

/// Checks `result` (of a frame `dt` seconds after the previous one) against the options. `T_world_predicted`
/// is the motion-model prediction for this frame; pass nullptr to skip the jump check (first frame, or a pose
/// that is expected to be far from the prediction, e.g. after recovery). An all-zero information matrix
/// means "not provided" and skips the degeneracy check.
HealthReport checkTrackingHealth(const TrackingResult& result, const Eigen::Isometry3d* T_world_predicted,
                                 double dt, const HealthOptions& options);

/// Throws Error naming the option for a negative or non-finite threshold.
void validate(const HealthOptions& options);

}  // namespace rgbdslam
