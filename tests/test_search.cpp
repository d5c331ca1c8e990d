// Nearest-neighbour search backends (seed 000 Sect. 3.3, 4.2): exact ones identical to brute force, the
// approximate one-shot RBC's error reported and loosely bounded, the Fig. 5 cover structure, edge cases.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <set>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/simd.h"
#include "rgbdslam/search/nearest_neighbour.h"
#include "rgbdslam/search/random_ball_cover.h"
#include "test_search_frames.h"
#include "test_util.h"

using namespace rgbdslam;
using rgbdslam::test::SearchPoints;

namespace {

const std::vector<std::string> kExact = {"kdtree", "rbc-exact"};

template <int D>
std::vector<Neighbour> bruteForce(const SearchPoints<D>& fixed, const SearchPoints<D>& queries, int k,
                                  float max_distance = NearestNeighbourSearch<D>::kNoLimit) {
  auto bf = makeNearestNeighbourSearch<D>("bf");
  bf->build(fixed);
  return bf->knn(queries, k, max_distance);
}

/// Exact means the same indices as brute force, except that tied distances may swap (they do not here: every
/// backend breaks ties towards the lower index, and this checks it); the distances must be equal bit for bit.
template <int D>
void expectIdenticalToBruteForce(const std::string& backend, const SearchPoints<D>& fixed,
                                 const SearchPoints<D>& queries, int k, float max_distance,
                                 const SearchOptions& options = {}) {
  SCOPED_TRACE(backend + " D=" + std::to_string(D) + " k=" + std::to_string(k));
  const auto reference = bruteForce<D>(fixed, queries, k, max_distance);
  auto search = makeNearestNeighbourSearch<D>(backend, options);
  search->build(fixed);
  const auto result = search->knn(queries, k, max_distance);
  ASSERT_EQ(result.size(), reference.size());
  int mismatches = 0;
  for (std::size_t i = 0; i < result.size(); ++i) {
    if (result[i].index != reference[i].index || result[i].squared_distance != reference[i].squared_distance) {
      if (++mismatches <= 5)
        ADD_FAILURE() << "slot " << i << ": " << result[i].index << " (" << result[i].squared_distance
                      << ") vs brute force " << reference[i].index << " (" << reference[i].squared_distance << ")";
    }
  }
  EXPECT_EQ(mismatches, 0);
}

struct ApproxStats {
  double fraction_exact = 0;   ///< queries whose approximate neighbour has the exact distance
  double mean_extra = 0;       ///< mean of (approximate - exact) Euclidean distance over all queries
  double max_extra = 0;
};

template <int D>
ApproxStats approximateStats(const SearchPoints<D>& fixed, const SearchPoints<D>& queries,
                             const SearchOptions& options) {
  const auto reference = bruteForce<D>(fixed, queries, 1);
  auto rbc = makeNearestNeighbourSearch<D>("rbc-approx", options);
  rbc->build(fixed);
  const auto result = rbc->nearest(queries);
  ApproxStats stats;
  for (std::size_t i = 0; i < queries.size(); ++i) {
    EXPECT_TRUE(result[i].found());
    // The approximate neighbour is a real fixed point at the reported distance, never nearer than the exact one.
    EXPECT_EQ(result[i].squared_distance,
              squaredDistance<D>(queries[i].data(), rbc->points(), result[i].index));
    EXPECT_GE(result[i].squared_distance, reference[i].squared_distance);
    const double extra = std::sqrt(double(result[i].squared_distance)) - std::sqrt(double(reference[i].squared_distance));
    stats.fraction_exact += result[i].squared_distance == reference[i].squared_distance;
    stats.mean_extra += extra;
    stats.max_extra = std::max(stats.max_extra, extra);
  }
  stats.fraction_exact /= double(queries.size());
  stats.mean_extra /= double(queries.size());
  return stats;
}

/// Integer lattice points: many exactly tied distances.
template <int D>
SearchPoints<D> latticePoints(int n, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> u(0, 6);
  SearchPoints<D> points(n);
  for (auto& p : points)
    for (int d = 0; d < D; ++d) p[d] = float(u(rng));
  return points;
}

}  // namespace

TEST(SearchExact, RandomPoints3D) {
  const auto fixed = test::randomPoints<3>(3000, 1), queries = test::randomPoints<3>(700, 2);
  for (const auto& backend : kExact)
    for (int k : {1, 4}) expectIdenticalToBruteForce<3>(backend, fixed, queries, k, NearestNeighbourSearch<3>::kNoLimit);
}

TEST(SearchExact, RandomPoints6D) {
  const auto fixed = test::randomPoints<6>(3000, 3), queries = test::randomPoints<6>(700, 4);
  for (const auto& backend : kExact)
    for (int k : {1, 4}) expectIdenticalToBruteForce<6>(backend, fixed, queries, k, NearestNeighbourSearch<6>::kNoLimit);
}

TEST(SearchExact, TiesBreakTowardsLowerIndexLikeBruteForce) {
  // 3^3 lattice values, 2000 points: most points have several duplicates and many equidistant neighbours.
  const auto fixed = latticePoints<3>(2000, 5), queries = latticePoints<3>(300, 6);
  for (const auto& backend : kExact)
    for (int k : {1, 7}) expectIdenticalToBruteForce<3>(backend, fixed, queries, k, NearestNeighbourSearch<3>::kNoLimit);
  const auto fixed6 = latticePoints<6>(2000, 7), queries6 = latticePoints<6>(300, 8);
  for (const auto& backend : kExact) expectIdenticalToBruteForce<6>(backend, fixed6, queries6, 3, 4.0f);
}

TEST(SearchExact, RadiusLimitRejectsFartherPoints) {
  const auto fixed = test::randomPoints<3>(2000, 9), queries = test::randomPoints<3>(500, 10);
  const float max_distance = 0.05f;
  const auto reference = bruteForce<3>(fixed, queries, 3, max_distance);
  int found = 0, missing = 0;
  for (const auto& n : reference) {
    if (n.found()) {
      ++found;
      EXPECT_LE(n.squared_distance, max_distance * max_distance);
    } else {
      ++missing;
    }
  }
  EXPECT_GT(found, 0);
  EXPECT_GT(missing, 0);  // the limit really cuts
  for (const auto& backend : kExact) expectIdenticalToBruteForce<3>(backend, fixed, queries, 3, max_distance);
  // The approximate RBC obeys the limit too.
  auto rbc = makeNearestNeighbourSearch<3>("rbc-approx");
  rbc->build(fixed);
  for (const auto& n : rbc->knn(queries, 3, max_distance))
    if (n.found()) {
      EXPECT_LE(n.squared_distance, max_distance * max_distance);
    }
}

TEST(SearchExact, RbcExactWithAnyRepresentativeCount) {
  const auto fixed = test::randomPoints<3>(1500, 11), queries = test::randomPoints<3>(300, 12);
  for (int r : {1, 7, 200, 1500}) {
    SearchOptions options;
    options.representatives = r;
    options.seed = 3;
    expectIdenticalToBruteForce<3>("rbc-exact", fixed, queries, 2, NearestNeighbourSearch<3>::kNoLimit, options);
  }
}

TEST(SearchApprox, ErrorOnRandomPointsIsSmall) {
  const auto fixed = test::randomPoints<3>(4096, 13), queries = test::randomPoints<3>(2000, 14);
  const ApproxStats stats = approximateStats<3>(fixed, queries, {});
  std::cout << "[ stats    ] rbc-approx, random 3-D, N=4096, R=64: fraction exact " << stats.fraction_exact
            << ", mean extra distance " << stats.mean_extra << ", max extra " << stats.max_extra << "\n";
  EXPECT_GT(stats.fraction_exact, 0.6);
  EXPECT_LT(stats.mean_extra, 0.01);  // nearest-neighbour spacing here is ~0.05
}

TEST(SearchApprox, OneRepresentativeOrAllAreExact) {
  // Seed 000 Sect. 5.3: |R| = 1 and |R| = |F| both degenerate into brute force.
  const auto fixed = test::randomPoints<6>(500, 15), queries = test::randomPoints<6>(200, 16);
  for (int r : {1, 500}) {
    SearchOptions options;
    options.representatives = r;
    expectIdenticalToBruteForce<6>("rbc-approx", fixed, queries, 1, NearestNeighbourSearch<6>::kNoLimit, options);
  }
}

TEST(SearchApprox, DeterministicForASeed) {
  const auto fixed = test::randomPoints<6>(3000, 17), queries = test::randomPoints<6>(500, 18);
  SearchOptions options;
  options.seed = 42;
  auto a = makeNearestNeighbourSearch<6>("rbc-approx", options), b = makeNearestNeighbourSearch<6>("rbc-approx", options);
  a->build(fixed);
  b->build(fixed);
  const auto ra = a->knn(queries, 2), rb = b->knn(queries, 2);
  for (std::size_t i = 0; i < ra.size(); ++i) {
    ASSERT_EQ(ra[i].index, rb[i].index);
    ASSERT_EQ(ra[i].squared_distance, rb[i].squared_distance);
  }
  const SoaPoints<6> soa{std::span<const Eigen::Matrix<float, 6, 1>>(fixed)};
  EXPECT_EQ(buildRandomBallCover<6>(soa, 55, 42).representative_ids, buildRandomBallCover<6>(soa, 55, 42).representative_ids);
  EXPECT_NE(buildRandomBallCover<6>(soa, 55, 42).representative_ids, buildRandomBallCover<6>(soa, 55, 43).representative_ids);
}

TEST(RandomBallCover, PermutedDatabaseMatchesFig5) {
  const auto fixed = test::randomPoints<3>(2000, 19);
  const SoaPoints<3> soa{std::span<const Eigen::Vector3f>(fixed)};
  const int r_count = defaultRepresentativeCount(2000);
  EXPECT_EQ(r_count, 45);
  const auto cover = buildRandomBallCover<3>(soa, r_count, 7);
  ASSERT_EQ(cover.size(), r_count);
  EXPECT_EQ(std::set<int>(cover.representative_ids.begin(), cover.representative_ids.end()).size(), std::size_t(r_count));
  ASSERT_EQ(cover.offsets.size(), std::size_t(r_count + 1));
  EXPECT_EQ(cover.offsets.front(), 0);
  EXPECT_EQ(cover.offsets.back(), 2000);
  for (int r = 0; r < r_count; ++r) EXPECT_EQ(cover.offsets[r + 1] - cover.offsets[r], cover.counts[r]);
  std::vector<int> sorted_ids = cover.permuted_ids;
  std::sort(sorted_ids.begin(), sorted_ids.end());
  std::vector<int> all(2000);
  std::iota(all.begin(), all.end(), 0);
  EXPECT_EQ(sorted_ids, all);  // a permutation
  for (int r = 0; r < r_count; ++r) {
    for (int slot = cover.offsets[r]; slot < cover.offsets[r + 1]; ++slot) {
      const int id = cover.permuted_ids[slot];
      if (slot > cover.offsets[r]) {  // sorted by (distance to the representative, id)
        EXPECT_TRUE(cover.slot_distances[slot - 1] < cover.slot_distances[slot] ||
                    (cover.slot_distances[slot - 1] == cover.slot_distances[slot] && cover.permuted_ids[slot - 1] < id));
      }
      EXPECT_EQ(cover.slot_distances[slot], std::sqrt(squaredDistance<3>(fixed[id].data(), cover.representatives, r)));
      EXPECT_EQ(cover.permuted.point(slot), fixed[id]);
      // Each fixed point sits in the list of its nearest representative (lower one on ties).
      float best = std::numeric_limits<float>::infinity();
      int best_r = -1;
      for (int s = 0; s < r_count; ++s) {
        const float d = (fixed[id] - fixed[cover.representative_ids[s]]).squaredNorm();
        if (d < best) best = d, best_r = s;
      }
      EXPECT_EQ(best_r, r) << "fixed point " << id;
      EXPECT_LE(cover.slot_distances[slot], cover.radii[r]);
    }
  }
  EXPECT_THROW(buildRandomBallCover<3>(soa, 0, 1), Error);
  EXPECT_THROW(buildRandomBallCover<3>(soa, 2001, 1), Error);
}

TEST(SearchEdgeCases, EmptySetNonFinitePointAndBadArguments) {
  for (const auto& backend : searchBackendNames()) {
    SCOPED_TRACE(backend);
    auto search = makeNearestNeighbourSearch<3>(backend);
    const SearchPoints<3> queries = {Eigen::Vector3f::Zero()};
    EXPECT_THROW(search->knn(queries, 1), Error);  // not built
    EXPECT_THROW(search->build(SearchPoints<3>{}), Error);
    EXPECT_FALSE(search->built());
    EXPECT_THROW(search->build(SearchPoints<3>{Eigen::Vector3f::Zero(), Eigen::Vector3f(0, NAN, 0)}), Error);
    search->build(SearchPoints<3>{Eigen::Vector3f::Zero()});
    EXPECT_THROW(search->knn(queries, 0), Error);
    EXPECT_THROW(search->knn(queries, 1, -1.0f), Error);
    EXPECT_THROW(search->knn(queries, 1, NAN), Error);
    EXPECT_TRUE(search->knn(SearchPoints<3>{}, 1).empty());
  }
  EXPECT_THROW(makeNearestNeighbourSearch<3>("octree"), Error);
  SearchOptions bad;
  bad.representatives = -1;
  EXPECT_THROW(makeNearestNeighbourSearch<3>("rbc-approx", bad), Error);
}

TEST(SearchEdgeCases, OnePointDuplicatesKBeyondNAndNanQuery) {
  const SearchPoints<3> one = {Eigen::Vector3f(1, 2, 3)};
  SearchPoints<3> duplicates(5, Eigen::Vector3f(0.5f, 0.5f, 0.5f));
  duplicates.push_back(Eigen::Vector3f(2, 2, 2));
  const SearchPoints<3> queries = {Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(NAN, 0, 0),
                                   Eigen::Vector3f(INFINITY, 0, 0)};
  for (const auto& backend : searchBackendNames()) {
    SCOPED_TRACE(backend);
    auto search = makeNearestNeighbourSearch<3>(backend);
    search->build(one);
    auto result = search->knn(queries, 3);
    ASSERT_EQ(result.size(), 9u);
    EXPECT_EQ(result[0].index, 0);
    EXPECT_FLOAT_EQ(result[0].squared_distance, 14.0f);
    for (int i = 1; i < 9; ++i) EXPECT_FALSE(result[i].found()) << i;  // k > N, NaN and inf queries: no result
    EXPECT_TRUE(std::isinf(result[1].squared_distance));

    search->build(duplicates);
    result = search->knn(queries, 7);
    for (int j = 0; j < 5; ++j) {  // all five duplicates, in index order, then the far point, then nothing
      EXPECT_EQ(result[j].index, j);
      EXPECT_FLOAT_EQ(result[j].squared_distance, 0.75f);
    }
    EXPECT_EQ(result[5].index, 5);
    EXPECT_FALSE(result[6].found());
    EXPECT_FALSE(search->nearest(queries)[1].found());
  }
}

TEST(SearchRealFrames, ExactBackendsAndApproximateErrorOnTumPair) {
  RGBDSLAM_REQUIRE_DATA(folder, "tum_fr1_rpy_100");
  const TumDataset dataset(folder);
  const float alpha = 0.8f;  // scene default of seed 000 Sect. 5.1
  const auto fixed3 = test::frameLandmarks<3>(dataset, 0, 4096, alpha, 1);
  const auto moving3 = test::frameLandmarks<3>(dataset, 1, 4096, alpha, 2);
  const auto fixed6 = test::frameLandmarks<6>(dataset, 0, 4096, alpha, 1);
  const auto moving6 = test::frameLandmarks<6>(dataset, 1, 4096, alpha, 2);
  ASSERT_EQ(fixed3.size(), 4096u);
  ASSERT_EQ(moving6.size(), 4096u);
  for (const auto& backend : kExact) {
    expectIdenticalToBruteForce<3>(backend, fixed3, moving3, 1, NearestNeighbourSearch<3>::kNoLimit);
    expectIdenticalToBruteForce<6>(backend, fixed6, moving6, 1, NearestNeighbourSearch<6>::kNoLimit);
    expectIdenticalToBruteForce<6>(backend, fixed6, moving6, 5, 0.05f);
  }
  // Approximate one-shot RBC, |R| = sqrt(N) = 64 (seed 000 Sect. 5.3 / Fig. 10): error in millimetres.
  const ApproxStats s3 = approximateStats<3>(fixed3, moving3, {});
  const ApproxStats s6 = approximateStats<6>(fixed6, moving6, {});
  std::cout << "[ stats    ] rbc-approx on tum_fr1_rpy_100 frames 0/1, N=4096, R=64:\n"
            << "             3-D: fraction exact " << s3.fraction_exact << ", mean extra distance "
            << 1e3 * s3.mean_extra << " mm, max " << 1e3 * s3.max_extra << " mm\n"
            << "             6-D (alpha 0.8): fraction exact " << s6.fraction_exact << ", mean extra distance "
            << 1e3 * s6.mean_extra << " (weighted units x 1e3), max " << 1e3 * s6.max_extra << "\n";
  EXPECT_GT(s3.fraction_exact, 0.5);
  EXPECT_LT(s3.mean_extra, 0.005);  // 5 mm (measured 1.2 mm)
  EXPECT_GT(s6.fraction_exact, 0.5);
  EXPECT_LT(s6.mean_extra, 0.005);  // measured 1.8e-3
}

/// Every backend's answers with the kernels of `path` (the scans of each RBC tier, the construction's mapping,
/// brute force, the distance buffers of rbc-exact and k > 1).
template <int D>
std::vector<std::vector<Neighbour>> answersWithPath(const std::string& path, const std::string& backend, int n,
                                                    float overlap) {
  const auto fixed = latticePoints<D>(n, 40 + n), queries = latticePoints<D>(97, 41);
  const auto random_fixed = test::randomPoints<D>(n, 42 + n), random_queries = test::randomPoints<D>(97, 43);
  SearchOptions options;
  options.overlap = overlap;
  auto search = makeNearestNeighbourSearch<D>(backend, options);
  setSearchSimdPath(path);
  std::vector<std::vector<Neighbour>> results;
  search->build(fixed);
  results.push_back(search->knn(queries, 1));
  results.push_back(search->knn(queries, 3, 2.5f));
  search->build(random_fixed);
  results.push_back(search->knn(random_queries, 1));
  results.push_back(search->knn(random_queries, 1, 0.3f));
  results.push_back(search->knn(random_queries, 2));
  SearchMemory memory;  // two calls: the second one may reuse the first one's state
  for (int call = 0; call < 2; ++call) {
    auto moved = random_queries;
    for (auto& p : moved) p[0] += 0.001f * float(call);
    results.emplace_back();
    search->nearestWithMemory(moved, memory, results.back(), call == 0 ? NearestNeighbourSearch<D>::kNoLimit : 0.3f);
  }
  setSearchSimdPath("auto");
  return results;
}

template <int D>
void expectEveryPathMatchesScalar() {
  const std::vector<std::string> paths = searchSimdPaths();
  if (paths.size() < 2) GTEST_SKIP() << "no vector path on this CPU: only the scalar kernel runs";
  // Sizes around the 4-, 8- and 16-lane blocks (and their interleaved pairs) of the vector kernels, lattice ties,
  // a radius limit, k = 1 and k > 1.
  for (int n : {1, 3, 4, 5, 7, 8, 9, 15, 16, 17, 31, 32, 33, 100, 1000}) {
    for (const auto& backend : searchBackendNames()) {
      for (float overlap : {0.0f, 0.7f}) {
        const auto reference = answersWithPath<D>("scalar", backend, n, overlap);
        for (std::size_t p = 1; p < paths.size(); ++p) {
          SCOPED_TRACE(paths[p] + " " + backend + " D=" + std::to_string(D) + " n=" + std::to_string(n) +
                       " overlap=" + std::to_string(overlap));
          const auto got = answersWithPath<D>(paths[p], backend, n, overlap);
          ASSERT_EQ(got.size(), reference.size());
          for (std::size_t r = 0; r < reference.size(); ++r)
            for (std::size_t i = 0; i < reference[r].size(); ++i) {
              ASSERT_EQ(reference[r][i].index, got[r][i].index) << "result " << r << " slot " << i;
              ASSERT_EQ(reference[r][i].squared_distance, got[r][i].squared_distance) << "result " << r;
            }
        }
      }
    }
  }
}

TEST(SearchKernels, EveryVectorPathMatchesTheScalarTwinBitForBit3D) { expectEveryPathMatchesScalar<3>(); }
TEST(SearchKernels, EveryVectorPathMatchesTheScalarTwinBitForBit6D) { expectEveryPathMatchesScalar<6>(); }

TEST(SearchKernels, SimdPathCanBeForcedAndReported) {
  const std::vector<std::string> paths = searchSimdPaths();
  ASSERT_FALSE(paths.empty());
  EXPECT_EQ(paths.front(), "scalar");
  for (const auto& p : paths) {
    setSearchSimdPath(p);
    EXPECT_EQ(searchSimdPath(), p);
  }
  setSearchSimdPath("auto");
  EXPECT_EQ(searchSimdPath(), paths.back());
  EXPECT_THROW(setSearchSimdPath("avx9000"), Error);
  // RGBDSLAM_SIMD has one vocabulary for every kernel (core/simd.h): each of its words is a search path too.
  for (const char* word : {"auto", "scalar", "sse4", "avx2", "avx512"}) {
    const simd::Path p = simd::parsePath(word);
    if (p == simd::Path::Auto || p == simd::Path::Scalar ||
        std::find(paths.begin(), paths.end(), std::string(word)) != paths.end()) {
      EXPECT_NO_THROW(setSearchSimdPath(word)) << word;
    }
  }
  setSearchSimdPath("auto");
  // run.json names the search's instruction set with the other kernels'.
  const nlohmann::json report = simd::simdReport();
  ASSERT_TRUE(report["kernels"].contains("search.nearest_scan"));
  setSearchSimdPath("scalar");
  EXPECT_EQ(simd::simdReport()["kernels"]["search.nearest_scan"], "scalar");
  setSearchSimdPath("auto");
}

TEST(RandomBallCover, OverlapListsHoldTheMarginAndStaySorted) {
  const auto fixed = test::randomPoints<3>(3000, 44);
  const SoaPoints<3> soa{std::span<const Eigen::Vector3f>(fixed)};
  const auto plain = buildRandomBallCover<3>(soa, 55, 9);
  const auto cover = buildRandomBallCover<3>(soa, 55, 9, 0.5f);
  EXPECT_EQ(plain.margin, 0.0f);
  EXPECT_GT(cover.margin, 0.0f);
  EXPECT_EQ(cover.representative_ids, plain.representative_ids);
  EXPECT_GT(cover.offsets.back(), 3000);  // duplicates now
  EXPECT_EQ(plain.offsets.back(), 3000);
  std::vector<int> memberships(3000, 0);
  for (int r = 0; r < cover.size(); ++r) {
    for (int slot = cover.offsets[r]; slot < cover.offsets[r + 1]; ++slot) {
      const int id = cover.permuted_ids[slot];
      ++memberships[id];
      if (slot > cover.offsets[r]) {  // sorted by (distance to the representative, id)
        EXPECT_TRUE(cover.slot_distances[slot - 1] < cover.slot_distances[slot] ||
                    (cover.slot_distances[slot - 1] == cover.slot_distances[slot] && cover.permuted_ids[slot - 1] < id));
      }
      EXPECT_EQ(cover.permuted.point(slot), fixed[id]);
      // Within the margin of the point's own (nearest) representative distance.
      float own = std::numeric_limits<float>::infinity();
      for (int s = 0; s < cover.size(); ++s) own = std::min(own, (fixed[id] - fixed[cover.representative_ids[s]]).norm());
      const float here = (fixed[id] - fixed[cover.representative_ids[r]]).norm();
      EXPECT_LE(here, own + cover.margin * (1.0f + 1e-5f) + 1e-6f);
    }
  }
  for (int id = 0; id < 3000; ++id) EXPECT_GE(memberships[id], 1) << id;
  EXPECT_THROW(buildRandomBallCover<3>(soa, 55, 9, -1.0f), Error);
}

TEST(SearchApprox, OverlapIsExactWithinHalfTheMarginAndReducesTheError) {
  const auto fixed = test::randomPoints<6>(4096, 45), queries = test::randomPoints<6>(1500, 46);
  const auto reference = bruteForce<6>(fixed, queries, 1);
  SearchOptions options;
  options.overlap = 0.6f;
  auto rbc = makeNearestNeighbourSearch<6>("rbc-approx", options);
  rbc->build(fixed);
  const auto result = rbc->nearest(queries);
  const SoaPoints<6> soa{std::span<const Eigen::Matrix<float, 6, 1>>(fixed)};
  const float margin = buildRandomBallCover<6>(soa, defaultRepresentativeCount(4096), 0, 0.6f).margin;
  int guaranteed = 0;
  for (std::size_t i = 0; i < queries.size(); ++i) {
    // Slightly inside half the margin, so float rounding of the construction's test cannot matter.
    if (std::sqrt(reference[i].squared_distance) < 0.499f * margin) {
      ++guaranteed;
      EXPECT_EQ(result[i].index, reference[i].index) << "query " << i;
    }
  }
  EXPECT_GT(guaranteed, 30);  // the guarantee covers a real share of the queries (75 here)
  const ApproxStats plain = approximateStats<6>(fixed, queries, {});
  const ApproxStats overlapped = approximateStats<6>(fixed, queries, options);
  std::cout << "[ stats    ] rbc-approx random 6-D N=4096: mean extra distance " << plain.mean_extra
            << " without overlap, " << overlapped.mean_extra << " with overlap 0.6\n";
  EXPECT_LT(overlapped.mean_extra, 0.5 * plain.mean_extra);
  EXPECT_GT(overlapped.fraction_exact, plain.fraction_exact);
  SearchOptions bad;
  bad.overlap = -0.5f;
  EXPECT_THROW(makeNearestNeighbourSearch<6>("rbc-approx", bad), Error);
}

namespace {

/// Seed 000's one-shot search written out plainly on the cover: the nearest representative (lowest index on
/// ties), then a scan of its whole list (lowest id on ties) within the limit.
template <int D>
std::vector<Neighbour> oneShotReference(const SearchPoints<D>& fixed, const SearchPoints<D>& queries,
                                        const SearchOptions& options, float max_distance) {
  const SoaPoints<D> soa{std::span<const Eigen::Matrix<float, D, 1>>(fixed)};
  const int r_count = options.representatives > 0 ? options.representatives : defaultRepresentativeCount(soa.size());
  const auto cover = buildRandomBallCover<D>(soa, r_count, options.seed, options.overlap);
  const float max_squared = max_distance * max_distance;
  std::vector<Neighbour> out(queries.size());
  for (std::size_t q = 0; q < queries.size(); ++q) {
    if (!queries[q].allFinite()) continue;
    int rep = 0;
    float rep_d = squaredDistance<D>(queries[q].data(), cover.representatives, 0);
    for (int r = 1; r < r_count; ++r) {
      const float d = squaredDistance<D>(queries[q].data(), cover.representatives, r);
      if (d < rep_d) rep_d = d, rep = r;
    }
    for (int slot = cover.offsets[rep]; slot < cover.offsets[rep + 1]; ++slot) {
      const int id = cover.permuted_ids[slot];
      const float d = squaredDistance<D>(queries[q].data(), soa, id);
      if (d > max_squared) continue;
      if (!out[q].found() || d < out[q].squared_distance || (d == out[q].squared_distance && id < out[q].index))
        out[q] = {id, d};
    }
  }
  return out;
}

template <int D>
void expectSame(const std::vector<Neighbour>& got, const std::vector<Neighbour>& want, const std::string& what) {
  ASSERT_EQ(got.size(), want.size()) << what;
  int mismatches = 0;
  for (std::size_t i = 0; i < want.size(); ++i)
    if (got[i].index != want[i].index || got[i].squared_distance != want[i].squared_distance)
      if (++mismatches <= 5)
        ADD_FAILURE() << what << " query " << i << ": " << got[i].index << " (" << got[i].squared_distance
                      << ") vs " << want[i].index << " (" << want[i].squared_distance << ")";
  EXPECT_EQ(mismatches, 0) << what;
}

}  // namespace

// The pruned list scan (lists sorted by distance to the representative, only the annulus the triangle inequality
// allows is scanned) returns what a scan of the whole list returns, ties and limits included, on every SIMD path.
TEST(SearchApprox, PrunedListScanReturnsTheOneShotAnswer) {
  for (const auto& path : searchSimdPaths()) {
    setSearchSimdPath(path);
    for (float overlap : {0.0f, 0.7f}) {
      for (float limit : {NearestNeighbourSearch<6>::kNoLimit, 0.25f, 0.0f}) {
        SCOPED_TRACE(path + " overlap " + std::to_string(overlap) + " limit " + std::to_string(limit));
        SearchOptions options;
        options.overlap = overlap;
        options.seed = 5;
        const auto fixed = test::randomPoints<6>(3000, 50), queries = test::randomPoints<6>(700, 51);
        auto rbc = makeNearestNeighbourSearch<6>("rbc-approx", options);
        rbc->build(fixed);
        expectSame<6>(rbc->knn(queries, 1, limit), oneShotReference<6>(fixed, queries, options, limit), "random 6-D");
        const auto lattice = latticePoints<3>(800, 52), lattice_queries = latticePoints<3>(300, 53);  // ties
        auto rbc3 = makeNearestNeighbourSearch<3>("rbc-approx", options);
        rbc3->build(lattice);
        expectSame<3>(rbc3->knn(lattice_queries, 1, limit), oneShotReference<3>(lattice, lattice_queries, options, limit),
                      "lattice 3-D");
      }
    }
  }
  setSearchSimdPath("auto");
}

// nearestWithMemory (the ICP path: same queries again after a small pose update) must return knn(k = 1) bit for
// bit while reusing the remembered representative for most queries; state of another build is never used.
TEST(SearchApprox, NearestWithMemoryMatchesKnnBitForBitAndReuses) {
  for (const auto& path : searchSimdPaths()) {
    setSearchSimdPath(path);
    SCOPED_TRACE(path);
    const auto fixed = test::randomPoints<6>(4096, 60);
    auto queries = test::randomPoints<6>(1000, 61);
    queries[7][2] = std::numeric_limits<float>::quiet_NaN();  // a bad query gets no answer, not an exception
    SearchOptions options;
    options.overlap = 0.35f;
    auto rbc = makeNearestNeighbourSearch<6>("rbc-approx", options);
    rbc->build(fixed);
    SearchMemory memory;
    std::vector<Neighbour> got;
    std::mt19937 rng(62);
    std::normal_distribution<float> noise(0.0f, 1.0f);
    int most_reused = 0, most_answers_reused = 0;
    // Shrinking rigid-like steps of the first three coordinates (the geometry), a jump, then small steps again.
    const std::vector<float> steps = {0.05f, 0.02f, 0.01f, 0.003f, 0.001f, 1e-4f, 0.0f, 0.5f, 0.002f, 1e-5f};
    for (std::size_t call = 0; call < steps.size(); ++call) {
      const Eigen::Vector3f shift(noise(rng), noise(rng), noise(rng));
      for (auto& p : queries) p.template head<3>() += steps[call] * shift;
      const float limit = call % 3 == 2 ? 0.2f : NearestNeighbourSearch<6>::kNoLimit;
      rbc->nearestWithMemory(queries, memory, got, limit);
      expectSame<6>(got, rbc->knn(queries, 1, limit), "call " + std::to_string(call));
      if (call == 0) {
        EXPECT_EQ(memory.reused, 0);
      }
      most_reused = std::max(most_reused, memory.reused);
      most_answers_reused = std::max(most_answers_reused, memory.answers_reused);
    }
    EXPECT_GT(most_reused, 500) << "the shortcut is exercised";
    EXPECT_GT(most_answers_reused, 500) << "the list-scan shortcut is exercised";
    // A rebuild (another cover) must not use the old state.
    SearchOptions other = options;
    other.seed = 99;
    auto rbc2 = makeNearestNeighbourSearch<6>("rbc-approx", other);
    rbc2->build(fixed);
    rbc2->nearestWithMemory(queries, memory, got);
    EXPECT_EQ(memory.reused, 0);
    expectSame<6>(got, rbc2->knn(queries, 1), "other cover");
    // Every other backend: exactly knn.
    for (const auto& backend : {"bf", "kdtree", "rbc-exact"}) {
      auto search = makeNearestNeighbourSearch<6>(backend);
      search->build(fixed);
      SearchMemory m;
      search->nearestWithMemory(queries, m, got, 0.3f);
      expectSame<6>(got, search->knn(queries, 1, 0.3f), backend);
    }
    // Ties: lattice queries on lattice points, moved by steps that leave them on the lattice, then off it by
    // tiny ones; every call equals knn (the id rule decides ties, and a tied answer is never kept unscanned).
    const auto lattice = latticePoints<3>(800, 63);
    auto lattice_queries = latticePoints<3>(300, 64);
    auto rbc3 = makeNearestNeighbourSearch<3>("rbc-approx", options);
    rbc3->build(lattice);
    SearchMemory memory3;
    std::vector<Neighbour> got3;
    for (const float step : {0.0f, 0.0f, 1.0f, 1e-4f, 0.0f, 1e-6f}) {
      for (auto& p : lattice_queries) p.x() += step;
      rbc3->nearestWithMemory(lattice_queries, memory3, got3);
      expectSame<3>(got3, rbc3->knn(lattice_queries, 1), "lattice step " + std::to_string(step));
    }
  }
  setSearchSimdPath("auto");
}
