// TUM trajectory files. Parsing mirrors read_file_list of the TUM RGB-D tools (associate.py,
// Sturm et al., IROS 2012) so that the evaluator sees exactly the poses the reference scripts see.
#include "rgbdslam/io/trajectory.h"

#include "rgbdslam/io/file_io.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <sstream>
#include <string_view>
#include <system_error>
#include <vector>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"

namespace rgbdslam {
namespace {

// Python's str.strip() for the ASCII whitespace a text file can hold.
std::string_view stripWhitespace(std::string_view s) {
  constexpr std::string_view kWhitespace = " \t\n\r\v\f";
  const auto first = s.find_first_not_of(kWhitespace);
  if (first == std::string_view::npos) return {};
  const auto last = s.find_last_not_of(kWhitespace);
  return s.substr(first, last - first + 1);
}

// Python's float() for the forms found in trajectory files: optional sign, decimal or exponent
// notation, inf/nan. Returns false for anything else (trailing garbage included).
bool parseDouble(std::string_view text, double& value) {
  if (!text.empty() && text.front() == '+') {
    text.remove_prefix(1);
    if (!text.empty() && (text.front() == '+' || text.front() == '-')) return false;  // "+-1" is no number
  }
  if (text.empty()) return false;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  return ec == std::errc() && ptr == end;
}

// The rotation of numpy's transform44 (evaluate_rpe.py): the homogeneous-quaternion formula, which
// normalises implicitly; a quaternion with squared norm below 4 * machine epsilon gives the identity.
Eigen::Matrix3d rotationFromQuaternion(double qx, double qy, double qz, double qw) {
  double q[4] = {qx, qy, qz, qw};
  const double nq = qx * qx + qy * qy + qz * qz + qw * qw;
  if (nq < 4.0 * std::numeric_limits<double>::epsilon()) return Eigen::Matrix3d::Identity();
  const double f = std::sqrt(2.0 / nq);
  for (double& v : q) v *= f;
  double o[4][4];
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) o[r][c] = q[r] * q[c];
  Eigen::Matrix3d R;
  R << 1.0 - o[1][1] - o[2][2], o[0][1] - o[2][3], o[0][2] + o[1][3],  //
      o[0][1] + o[2][3], 1.0 - o[0][0] - o[2][2], o[1][2] - o[0][3],   //
      o[0][2] - o[1][3], o[1][2] + o[0][3], 1.0 - o[0][0] - o[1][1];
  return R;
}

}  // namespace

Trajectory readTumTrajectory(const std::string& path) {
  std::string data = readTextFile(path, "trajectory file");
  // data.replace(","," ").replace("\t"," ").split("\n")
  std::replace(data.begin(), data.end(), ',', ' ');
  std::replace(data.begin(), data.end(), '\t', ' ');

  std::map<double, Eigen::Isometry3d> poses;  // dict keyed by float(timestamp): later duplicates win
  std::size_t zero_quaternions = 0;
  std::size_t line_number = 0;
  std::size_t line_start = 0;
  while (line_start <= data.size()) {
    std::size_t line_end = data.find('\n', line_start);
    if (line_end == std::string::npos) line_end = data.size();
    const std::string_view line(data.data() + line_start, line_end - line_start);
    line_start = line_end + 1;
    ++line_number;
    if (line.empty() || line.front() == '#') continue;

    // [v.strip() for v in line.split(" ") if v.strip() != ""]
    std::vector<std::string_view> fields;
    std::size_t pos = 0;
    while (pos <= line.size()) {
      std::size_t next = line.find(' ', pos);
      if (next == std::string_view::npos) next = line.size();
      const std::string_view field = stripWhitespace(line.substr(pos, next - pos));
      if (!field.empty()) fields.push_back(field);
      pos = next + 1;
    }
    if (fields.size() <= 1) continue;  // read_file_list keeps only lines with more than one field
    if (fields.size() < 8)
      fail("trajectory file '{}', line {}: expected 8 numbers 'timestamp tx ty tz qx qy qz qw', found {} fields",
           path, line_number, fields.size());

    double v[8];
    for (int k = 0; k < 8; ++k) {
      if (!parseDouble(fields[k], v[k]))
        fail("trajectory file '{}', line {}: field {} '{}' is not a number", path, line_number, k + 1,
             printable(fields[k]));
      if (!std::isfinite(v[k]))
        fail("trajectory file '{}', line {}: field {} '{}' is not finite", path, line_number, k + 1,
             std::string(fields[k]));
    }
    const double nq = v[4] * v[4] + v[5] * v[5] + v[6] * v[6] + v[7] * v[7];
    if (nq < 4.0 * std::numeric_limits<double>::epsilon()) ++zero_quaternions;
    Eigen::Isometry3d T_world_cam = Eigen::Isometry3d::Identity();
    T_world_cam.translation() = Eigen::Vector3d(v[1], v[2], v[3]);
    T_world_cam.linear() = rotationFromQuaternion(v[4], v[5], v[6], v[7]);
    poses.insert_or_assign(v[0], T_world_cam);
  }
  if (poses.empty()) fail("trajectory file '{}' holds no pose", path);
  if (zero_quaternions > 0)
    spdlog::warn("trajectory file '{}': {} pose(s) with a zero quaternion, read as identity rotation", path,
                 zero_quaternions);

  Trajectory trajectory;
  trajectory.reserve(poses.size());
  for (const auto& [stamp, T] : poses) trajectory.push_back({stamp, T});
  return trajectory;
}

void writeTumTrajectory(const std::string& path, const Trajectory& trajectory, const std::string& header_comment) {
  std::string text;
  if (!header_comment.empty()) {
    std::istringstream lines(header_comment);
    for (std::string line; std::getline(lines, line);) text += "# " + line + "\n";
  }
  for (std::size_t i = 0; i < trajectory.size(); ++i) {
    const StampedPose& pose = trajectory[i];
    const Eigen::Vector3d t = pose.T_world_cam.translation();
    Eigen::Quaterniond q(pose.T_world_cam.linear());
    q.normalize();
    if (q.w() < 0) q.coeffs() = -q.coeffs();  // one canonical sign, so files diff cleanly
    if (!std::isfinite(pose.timestamp) || !t.allFinite() || !q.coeffs().allFinite())
      fail("cannot write trajectory '{}': pose {} (timestamp {}) is not finite", path, i, pose.timestamp);
    text += fmt::format("{:.6f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f}\n", pose.timestamp, t.x(), t.y(),
                        t.z(), q.x(), q.y(), q.z(), q.w());
  }

  writeFileAtomic(path, text);
}

bool interpolatePose(const Trajectory& trajectory, double t, Eigen::Isometry3d& T_world_cam, double max_gap) {
  if (trajectory.empty() || !std::isfinite(t)) return false;
  if (t < trajectory.front().timestamp || t > trajectory.back().timestamp) return false;
  // First sample strictly after t; the trajectory is sorted by time (as readTumTrajectory returns it).
  const auto after = std::upper_bound(trajectory.begin(), trajectory.end(), t,
                                      [](double value, const StampedPose& p) { return value < p.timestamp; });
  const auto before = std::prev(after);  // exists: t >= front
  if (before->timestamp == t) {
    T_world_cam = before->T_world_cam;
    return true;
  }
  if (after == trajectory.end()) return false;  // unreachable for t <= back, kept for safety
  const double gap = after->timestamp - before->timestamp;
  if (!(gap <= max_gap)) return false;
  const double s = (t - before->timestamp) / gap;
  T_world_cam = se3::interpolate(before->T_world_cam, after->T_world_cam, s);
  return true;
}

}  // namespace rgbdslam
