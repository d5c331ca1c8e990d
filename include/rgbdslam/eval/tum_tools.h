#pragma once
// Building blocks of the TUM RGB-D benchmark scripts (associate.py, evaluate_ate.py, evaluate_rpe.py;
// Sturm et al., IROS 2012), reproduced operation for operation -- ties included -- so that
// rgbdslam's numbers are the benchmark's numbers. computeAte/computeRpe (metrics.h) are built on them.
#include <Eigen/Core>
#include <cstddef>
#include <utility>
#include <vector>

namespace rgbdslam::tum {

/// evaluate_rpe.py find_closest_index: a binary search over the sorted list that remembers the closest
/// element it visited (strictly closer replaces). On ties the answer depends on the search path, like
/// the script's. Requires a non-empty list.
std::size_t findClosestIndex(const std::vector<double>& sorted, double t);

/// associate.py associate(): every (a, b) with |a - (b + offset)| < max_difference is a candidate;
/// candidates are taken greedily in (difference, a, b) order, each stamp used once; the result is
/// sorted by a. Both stamp lists must be sorted and free of duplicates. Returns index pairs (first, second).
std::vector<std::pair<std::size_t, std::size_t>> associate(const std::vector<double>& first,
                                                             const std::vector<double>& second, double offset,
                                                             double max_difference);

/// numpy.median: the middle value, or the mean of the two middle values for an even count. NaN if empty.
double median(std::vector<double> values);

/// evaluate_ate.py align(model, data): Horn's closed-form rigid alignment (no scale) through the SVD
/// of W^T with W = sum outer(model_c, data_c), reflection-corrected. data ~= rotation * model + translation.
struct RigidAlignment {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  std::vector<double> errors;  ///< |rotation * model_i + translation - data_i|
};
RigidAlignment alignHorn(const std::vector<Eigen::Vector3d>& model, const std::vector<Eigen::Vector3d>& data);

}  // namespace rgbdslam::tum
