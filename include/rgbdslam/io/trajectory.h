#pragma once
// Trajectories in the TUM format: "timestamp tx ty tz qx qy qz qw" per line, camera-to-world.
#include <Eigen/Geometry>
#include <string>
#include <vector>

namespace rgbdslam {

struct StampedPose {
  double timestamp = 0.0;
  Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
};
using Trajectory = std::vector<StampedPose>;

/// Reads a TUM trajectory exactly as the TUM tools' read_file_list does: '#' lines and blank lines are
/// skipped, commas and tabs count as spaces, the first 8 numbers of a line are used; lines with
/// fewer than 8 numbers or non-numeric fields are an Error naming file and line. Quaternions are
/// normalised. A later duplicate timestamp replaces the earlier one. The result is sorted by time.
/// Throws Error when the file is missing or holds no pose.
/// Details, as in the TUM scripts: a line is split on spaces after ',' and '\t' became spaces, each
/// field stripped, empty fields dropped; a line with a single field is skipped (read_file_list keeps
/// only lines with more than one); fields after the 8th are ignored. The rotation is built like
/// evaluate_rpe.py's transform44, so a quaternion with squared norm < 4 eps becomes the identity
/// (with a warning; evaluate_ate.py keeps such lines, evaluate_rpe.py drops exact zeros -- we keep them).
/// Non-finite values (nan, inf) are an Error rather than the RPE script's skip-with-warning.
Trajectory readTumTrajectory(const std::string& path);

/// Writes atomically (temporary file + rename), so a crash never leaves a truncated trajectory.
/// Timestamps with 6 decimals, translation and quaternion with 9 significant decimals.
void writeTumTrajectory(const std::string& path, const Trajectory& trajectory, const std::string& header_comment = "");

/// Pose at time t by geodesic interpolation between the two bracketing samples; false when t is outside
/// [front, back] or the bracketing samples are more than max_gap seconds apart.
bool interpolatePose(const Trajectory& trajectory, double t, Eigen::Isometry3d& T_world_cam, double max_gap = 0.5);

}  // namespace rgbdslam
