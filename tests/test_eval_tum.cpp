// The TUM script building blocks, on hand-worked cases: the binary search's tie behaviour, the greedy
// association, numpy's median, Horn's alignment.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/eval/tum_tools.h"

namespace rgbdslam {
namespace {

using Matches = std::vector<std::pair<std::size_t, std::size_t>>;

TEST(TumFindClosestIndex, ExactAndNearest) {
  const std::vector<double> L = {0.0, 1.0, 2.0, 3.0, 4.0};
  EXPECT_EQ(tum::findClosestIndex(L, 3.0), 3u);
  EXPECT_EQ(tum::findClosestIndex(L, 0.9), 1u);
  EXPECT_EQ(tum::findClosestIndex(L, -7.0), 0u);
  EXPECT_EQ(tum::findClosestIndex(L, 9.0), 4u);
  EXPECT_EQ(tum::findClosestIndex({5.0}, 1.0), 0u);
  EXPECT_THROW(tum::findClosestIndex({}, 1.0), Error);
}

TEST(TumFindClosestIndex, TiesFollowTheSearchPath) {
  // Worked by hand through the script. [0,1,2,3], t=1.5: middle 2 (|0.5| < 1.5, best 2), then
  // middle 1 (|0.5| is not < 0.5): the upper neighbour wins.
  EXPECT_EQ(tum::findClosestIndex({0.0, 1.0, 2.0, 3.0}, 1.5), 2u);
  // [0,1,2,3,4], t=2.5: middle 2 (best 2), middle 4, middle 3 (tie, not strictly closer): the lower wins.
  EXPECT_EQ(tum::findClosestIndex({0.0, 1.0, 2.0, 3.0, 4.0}, 2.5), 2u);
  // t=0.5 on [0,1]: L[0] sets difference 0.5, middle 1 ties: index 0.
  EXPECT_EQ(tum::findClosestIndex({0.0, 1.0}, 0.5), 0u);
  // [0,4,10,11], t=7: middle 2 (|3| < 7, best 2), middle 1 (|3| ties): index 2.
  EXPECT_EQ(tum::findClosestIndex({0.0, 4.0, 10.0, 11.0}, 7.0), 2u);
}

TEST(TumAssociate, GreedyByDifferenceNotOptimal) {
  // Candidates (0.5625, a0, b0), (0.4375, a1, b0), (0.5, a1, b1): the smallest takes a1 and b0, which
  // leaves no partner for a0 or b1 -- the script's greedy result has one match where two were possible.
  EXPECT_EQ(tum::associate({0.0, 1.0}, {0.5625, 1.5}, 0.0, 1.0), (Matches{{1, 0}}));
}

TEST(TumAssociate, TiesBreakBySmallerFirstThenSecondStamp) {
  // b = 0.125 is 0.125 from both a = 0 and a = 0.25 (exact in binary): the smaller a wins.
  EXPECT_EQ(tum::associate({0.0, 0.25}, {0.125}, 0.0, 0.2), (Matches{{0, 0}}));
  // a = 0.125 is equally far from b = 0 and b = 0.25: the smaller b wins.
  EXPECT_EQ(tum::associate({0.125}, {0.0, 0.25}, 0.0, 0.2), (Matches{{0, 0}}));
}

TEST(TumAssociate, StrictWindowOffsetAndSortedResult) {
  // |a - (b + offset)| < max_difference is strict: a difference of exactly 0.25 is no candidate.
  EXPECT_TRUE(tum::associate({1.0}, {1.25}, 0.0, 0.25).empty());
  EXPECT_EQ(tum::associate({1.0}, {1.25}, 0.0, 0.3), (Matches{{0, 0}}));
  // The offset is added to the second list's stamps.
  EXPECT_EQ(tum::associate({10.0, 11.0, 12.0}, {0.0, 1.0, 2.0}, 10.0, 0.02), (Matches{{0, 0}, {1, 1}, {2, 2}}));
  EXPECT_TRUE(tum::associate({10.0, 11.0, 12.0}, {0.0, 1.0, 2.0}, 0.0, 0.02).empty());
  // Several candidates per stamp, taken in difference order, reported sorted by the first stamp.
  const std::vector<double> first = {0.00, 0.03, 0.06, 0.09, 0.12};
  const std::vector<double> second = {0.005, 0.041, 0.069, 0.2};
  EXPECT_EQ(tum::associate(first, second, 0.0, 0.02), (Matches{{0, 0}, {1, 1}, {2, 2}}));
}

TEST(TumMedian, OddEvenAndEmpty) {
  EXPECT_EQ(tum::median({3.0, 1.0, 2.0}), 2.0);
  EXPECT_EQ(tum::median({4.0, 1.0, 3.0, 2.0}), 2.5);
  EXPECT_EQ(tum::median({7.0}), 7.0);
  EXPECT_TRUE(std::isnan(tum::median({})));
}

TEST(ErrorStatsTest, NumpyDefinitions) {
  const ErrorStats s = ErrorStats::of({1.0, 2.0, 3.0, 4.0});
  EXPECT_DOUBLE_EQ(s.rmse, std::sqrt(30.0 / 4.0));
  EXPECT_DOUBLE_EQ(s.mean, 2.5);
  EXPECT_DOUBLE_EQ(s.median, 2.5);
  EXPECT_DOUBLE_EQ(s.std, std::sqrt(1.25));  // population, not sample (sqrt(5/3))
  EXPECT_EQ(s.min, 1.0);
  EXPECT_EQ(s.max, 4.0);
  const ErrorStats odd = ErrorStats::of({5.0, 0.0, 1.0});
  EXPECT_EQ(odd.median, 1.0);
  EXPECT_DOUBLE_EQ(odd.std, std::sqrt((9.0 + 4.0 + 1.0) / 3.0));  // mean 2
}

TEST(TumAlignHorn, RecoversARandomRigidTransformExactly) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  for (int trial = 0; trial < 20; ++trial) {
    Vector6d xi;
    for (int k = 0; k < 6; ++k) xi[k] = u(rng);
    const Eigen::Isometry3d T = se3::exp(xi);
    std::vector<Eigen::Vector3d> model, data;
    for (int i = 0; i < 30; ++i) {
      model.emplace_back(u(rng), u(rng), trial % 2 ? 0.0 : u(rng));  // planar sets every other trial
      data.push_back(T * model.back());
    }
    const tum::RigidAlignment a = tum::alignHorn(model, data);
    EXPECT_LT((a.rotation - T.linear()).norm(), 1e-12) << trial;
    EXPECT_LT((a.translation - T.translation()).norm(), 1e-12) << trial;
    EXPECT_NEAR(a.rotation.determinant(), 1.0, 1e-12);  // never a reflection
    for (double e : a.errors) EXPECT_LT(e, 1e-12);
  }
}

TEST(TumAlignHorn, NoScaleCorrection) {
  // A cube scaled by 1.2 about its centre: by symmetry the best rigid fit is the identity, and every
  // vertex is left 0.2 * sqrt(3) away -- Horn's alignment (as in evaluate_ate.py) does not fit scale.
  std::vector<Eigen::Vector3d> model, data;
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d p((i & 1) ? 1 : -1, (i & 2) ? 1 : -1, (i & 4) ? 1 : -1);
    data.push_back(p + Eigen::Vector3d(5, -3, 2));
    model.push_back(1.2 * p);
  }
  const tum::RigidAlignment a = tum::alignHorn(model, data);
  EXPECT_LT((a.rotation - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_LT((a.translation - Eigen::Vector3d(5, -3, 2)).norm(), 1e-12);
  for (double e : a.errors) EXPECT_NEAR(e, 0.2 * std::sqrt(3.0), 1e-12);
}

}  // namespace
}  // namespace rgbdslam
