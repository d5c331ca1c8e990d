// Operation-for-operation ports of the TUM RGB-D benchmark helpers (associate.py, evaluate_ate.py,
// evaluate_rpe.py; Sturm et al., "A Benchmark for the Evaluation of RGB-D SLAM Systems", IROS 2012).
#include "rgbdslam/eval/tum_tools.h"

#include "rgbdslam/io/dataset.h"

#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>

#include "rgbdslam/core/error.h"

namespace rgbdslam::tum {

std::size_t findClosestIndex(const std::vector<double>& L, double t) {
  if (L.empty()) fail("findClosestIndex: empty list");
  // Literal port; the ties (equal distances) resolve the way the script's search path does.
  std::size_t beginning = 0;
  double difference = std::abs(L[0] - t);
  std::size_t best = 0;
  std::size_t end = L.size();
  while (beginning < end) {
    const std::size_t middle = (end + beginning) / 2;  // int((end+beginning)/2) for non-negative ints
    if (std::abs(L[middle] - t) < difference) {
      difference = std::abs(L[middle] - t);
      best = middle;
    }
    if (t == L[middle]) return middle;
    if (L[middle] > t)
      end = middle;
    else
      beginning = middle + 1;
  }
  return best;
}

std::vector<std::pair<std::size_t, std::size_t>> associate(const std::vector<double>& first,
                                                             const std::vector<double>& second, double offset,
                                                             double max_difference) {
  // The io module's associateStamps is associate.py's rule (candidates |a - (b + offset)| < max_difference,
  // greedy by (difference, a, b)); one implementation serves the dataset reader and the evaluator.
  return associateStamps(first, second, offset, max_difference);
}

double median(std::vector<double> values) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  const std::size_t n = values.size();
  std::sort(values.begin(), values.end());
  if (n % 2 == 1) return values[n / 2];
  return (values[n / 2 - 1] + values[n / 2]) / 2.0;  // numpy: mean of the two middle values
}

RigidAlignment alignHorn(const std::vector<Eigen::Vector3d>& model, const std::vector<Eigen::Vector3d>& data) {
  if (model.size() != data.size()) fail("alignHorn: {} model points but {} data points", model.size(), data.size());
  if (model.empty()) fail("alignHorn: no points");
  const double n = static_cast<double>(model.size());
  Eigen::Vector3d model_mean = Eigen::Vector3d::Zero(), data_mean = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < model.size(); ++i) {
    model_mean += model[i];
    data_mean += data[i];
  }
  model_mean /= n;
  data_mean /= n;

  Eigen::Matrix3d W = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < model.size(); ++i) W += (model[i] - model_mean) * (data[i] - data_mean).transpose();
  // U, d, Vh = svd(W^T); S = diag(1, 1, -1) when det(U) det(Vh) < 0; rot = U S Vh.
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(W.transpose(), Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d U = svd.matrixU();
  const Eigen::Matrix3d Vh = svd.matrixV().transpose();
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  if (U.determinant() * Vh.determinant() < 0) S(2, 2) = -1.0;

  RigidAlignment alignment;
  alignment.rotation = U * S * Vh;
  alignment.translation = data_mean - alignment.rotation * model_mean;
  alignment.errors.reserve(model.size());
  for (std::size_t i = 0; i < model.size(); ++i)
    alignment.errors.push_back(((alignment.rotation * model[i] + alignment.translation) - data[i]).norm());
  return alignment;
}

}  // namespace rgbdslam::tum
