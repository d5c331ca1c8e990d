// The common search driver (validation, parallel batches), the brute-force reference and the factory.
#include "rgbdslam/search/nearest_neighbour.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>

#include "backends.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"
#include "scan.h"

namespace rgbdslam {

template <int D>
void NearestNeighbourSearch<D>::build(std::span<const Point> points) {
  built_ = false;
  if (points.empty()) fail("nearest-neighbour search ({}): the fixed point set is empty", name());
  if (points.size() > static_cast<std::size_t>(std::numeric_limits<int>::max() / 2))
    fail("nearest-neighbour search ({}): {} fixed points are more than supported", name(), points.size());
  for (std::size_t i = 0; i < points.size(); ++i)
    if (!points[i].allFinite())
      fail("nearest-neighbour search ({}): fixed point {} is not finite", name(), i);
  points_ = SoaPoints<D>(points);
  buildIndex();
  static std::atomic<std::uint64_t> next_build_id{1};
  build_id_ = next_build_id.fetch_add(1);
  built_ = true;
}

template <int D>
void NearestNeighbourSearch<D>::checkQuery(int k, float max_distance) const {
  if (!built_) fail("nearest-neighbour search ({}): knn() before build()", name());
  if (k < 1) fail("nearest-neighbour search ({}): k = {} must be at least 1", name(), k);
  if (!(max_distance >= 0.0f))
    fail("nearest-neighbour search ({}): max_distance = {} must be non-negative", name(), max_distance);
}

template <int D>
void NearestNeighbourSearch<D>::nearestWithMemory(std::span<const Point> queries, SearchMemory& memory,
                                                  std::vector<Neighbour>& out, float max_distance) const {
  checkQuery(1, max_distance);
  if (!usesMemory()) {
    memory.reused = 0;
    memory.answers_reused = 0;
    knn(queries, 1, out, max_distance);
    return;
  }
  const int n = static_cast<int>(queries.size());
  if (memory.build_id != build_id_ || memory.dimension != D || static_cast<int>(memory.representative.size()) != n) {
    memory.build_id = build_id_;
    memory.dimension = D;
    memory.anchor.assign(static_cast<std::size_t>(n) * D, 0.0f);
    memory.representative.assign(n, -1);
    memory.room.assign(n, -1.0f);
    memory.previous.assign(n, -1);
    memory.list_anchor.assign(static_cast<std::size_t>(n) * D, 0.0f);
    memory.list_room.assign(n, -1.0f);
  }
  out.assign(static_cast<std::size_t>(n), Neighbour{});
  const float max_squared = max_distance * max_distance;
  constexpr int kBlock = 64;
  const int blocks = (n + kBlock - 1) / kBlock;
  std::vector<MemoryReuse> reused(blocks);
  parallelFor(0, blocks, [&](int b) {
    const int begin = b * kBlock;
    const int end = std::min(n, begin + kBlock);
    reused[b] = searchBlockWithMemory(queries, begin, end, max_squared, memory, out.data());
  });
  memory.reused = 0;
  memory.answers_reused = 0;
  for (const MemoryReuse& r : reused) {
    memory.reused += r.representatives;
    memory.answers_reused += r.answers;
  }
}

template <int D>
void NearestNeighbourSearch<D>::knn(std::span<const Point> queries, int k, std::vector<Neighbour>& out,
                                    float max_distance) const {
  checkQuery(k, max_distance);
  const int n = static_cast<int>(queries.size());
  out.assign(static_cast<std::size_t>(n) * k, Neighbour{});
  // Squared limit; a limit whose square overflows is no limit.
  const float max_squared = max_distance * max_distance;
  constexpr int kBlock = 64;  // queries per task: amortises per-block scratch, keeps TBB overhead small
  const int blocks = (n + kBlock - 1) / kBlock;
  parallelFor(0, blocks, [&](int b) {
    const int begin = b * kBlock;
    const int end = std::min(n, begin + kBlock);
    searchBlock(queries, begin, end, k, max_squared, out.data() + static_cast<std::size_t>(begin) * k);
  });
}

namespace search_detail {
namespace {

/// Brute force: every query against every fixed point (the reference, seed 000 Sect. 3.3 "BF primitive").
template <int D>
class BruteForceSearch final : public NearestNeighbourSearch<D> {
 public:
  using typename NearestNeighbourSearch<D>::Point;
  std::string name() const override { return "bf"; }

 protected:
  void buildIndex() override {}
  void searchBlock(std::span<const Point> queries, int begin, int end, int k, float max_squared,
                   Neighbour* out) const override {
    const SoaPoints<D>& points = this->points();
    for (int q = begin; q < end; ++q) {
      if (!this->finiteQuery(queries[q])) continue;
      if (k == 1) {  // the ICP case: one fused scan, the minimum kept in registers
        const NearestInRange nearest = nearestInRange<D>(queries[q].data(), points, 0, points.size(), max_squared);
        if (nearest.position >= 0) out[q - begin] = {nearest.position, nearest.squared_distance};
        continue;
      }
      KBest best(out + static_cast<std::size_t>(q - begin) * k, k, max_squared);
      scanRange<D>(queries[q].data(), points, 0, points.size(), nullptr, best);
    }
  }
};

}  // namespace

template <int D>
std::unique_ptr<NearestNeighbourSearch<D>> makeBruteForce() {
  return std::make_unique<BruteForceSearch<D>>();
}

}  // namespace search_detail

std::vector<std::string> searchBackendNames() { return {"bf", "kdtree", "rbc-exact", "rbc-approx"}; }

template <int D>
std::unique_ptr<NearestNeighbourSearch<D>> makeNearestNeighbourSearch(std::string_view name,
                                                                      const SearchOptions& options) {
  if (options.representatives < 0)
    fail("nearest-neighbour search: representatives = {} must be >= 0 (0 = sqrt(N))", options.representatives);
  if (options.leaf_size < 1) fail("nearest-neighbour search: leaf_size = {} must be >= 1", options.leaf_size);
  if (!(options.overlap >= 0.0f) || !std::isfinite(options.overlap))
    fail("nearest-neighbour search: overlap = {} must be finite and >= 0", options.overlap);
  if (name == "bf") return search_detail::makeBruteForce<D>();
  if (name == "kdtree") return search_detail::makeKdTree<D>(options.leaf_size);
  if (name == "rbc-exact") return search_detail::makeRandomBallCoverSearch<D>(true, options.representatives, options.seed, 0.0f);
  if (name == "rbc-approx")
    return search_detail::makeRandomBallCoverSearch<D>(false, options.representatives, options.seed, options.overlap);
  fail("nearest-neighbour search: unknown backend '{}' (choose bf, kdtree, rbc-exact or rbc-approx)", name);
}

#define RGBDSLAM_SEARCH_INSTANTIATE(D)                                                                 \
  template class NearestNeighbourSearch<D>;                                                            \
  template std::unique_ptr<NearestNeighbourSearch<D>> makeNearestNeighbourSearch<D>(std::string_view, \
                                                                                    const SearchOptions&);
RGBDSLAM_SEARCH_DIMENSIONS(RGBDSLAM_SEARCH_INSTANTIATE)

}  // namespace rgbdslam
