// Random ball cover (Cayton 2012; seed 000 Sect. 3.3, 4.2, Fig. 3 and 5): the construction shared by both RBC
// backends, the exact search with triangle-inequality pruning and the paper's one-shot approximate search.
#include "rgbdslam/search/random_ball_cover.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

#include "backends.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"
#include "scan.h"

namespace rgbdslam {

int defaultRepresentativeCount(int n) { return std::max(1, static_cast<int>(std::lround(std::sqrt(double(n))))); }

template <int D>
RandomBallCover<D> buildRandomBallCover(const SoaPoints<D>& points, int representatives, std::uint64_t seed,
                                        float overlap) {
  using namespace search_detail;
  const int n = points.size();
  if (n == 0) fail("random ball cover: the fixed point set is empty");
  if (representatives < 1 || representatives > n)
    fail("random ball cover: {} representatives for {} fixed points (need 1..N)", representatives, n);
  if (!(overlap >= 0.0f) || !std::isfinite(overlap)) fail("random ball cover: overlap = {} must be finite and >= 0", overlap);
  const int r_count = representatives;
  constexpr float kInfinity = std::numeric_limits<float>::infinity();
  RandomBallCover<D> cover;

  // Fig. 3(a): representatives drawn at random from the fixed set (partial Fisher-Yates; '%' keeps the draw
  // identical across standard libraries, its bias is irrelevant here).
  std::vector<int> ids(n);
  std::iota(ids.begin(), ids.end(), 0);
  std::mt19937_64 rng(seed);
  for (int i = 0; i < r_count; ++i) {
    const int j = i + static_cast<int>(rng() % static_cast<std::uint64_t>(n - i));
    std::swap(ids[i], ids[j]);
  }
  cover.representative_ids.assign(ids.begin(), ids.begin() + r_count);
  cover.representatives.resize(r_count);
  for (int r = 0; r < r_count; ++r) cover.representatives.set(r, points.point(cover.representative_ids[r]));

  // Fig. 3(b), Sect. 3.3: the landmark-to-representative (LR) mapping, "in an inverse manner": the nearest
  // representative of every fixed point, by brute force, in parallel over the fixed points.
  std::vector<int> owner(n);
  std::vector<float> owner_squared(n);
  constexpr int kBlock = 256;
  parallelFor(0, (n + kBlock - 1) / kBlock, [&](int b) {
    float query[D];
    for (int i = b * kBlock, end = std::min(n, i + kBlock); i < end; ++i) {
      for (int d = 0; d < D; ++d) query[d] = points.row(d)[i];
      const NearestInRange nearest = nearestInRange<D>(query, cover.representatives, 0, r_count, kInfinity);
      owner[i] = std::max(0, nearest.position);  // finite points have finite distances: always found
      owner_squared[i] = nearest.squared_distance;
    }
  });

  // Optional overlap (not in the paper, whose lists partition the fixed set): a fixed point x also joins the list
  // of every other representative r with d(x, r) <= d(x, r_x) + margin, r_x its own. If a query's nearest
  // neighbour x* lies within margin / 2 of it, then with r_1 the query's nearest representative
  // d(x*, r_1) <= d(x*, q) + d(q, r_1) <= d(x*, q) + d(q, r_x*) <= 2 d(x*, q) + d(x*, r_x*): x* is in r_1's list and
  // the one-shot search finds it. The margin is overlap times the median distance of the fixed points to their
  // representatives, so the option does not depend on the units.
  std::vector<std::pair<int, int>> extra;  // (fixed point, representative), ascending by fixed point
  if (overlap > 0.0f && r_count > 1) {
    std::vector<float> own(owner_squared);
    std::nth_element(own.begin(), own.begin() + n / 2, own.end());
    cover.margin = overlap * std::sqrt(own[n / 2]);
    const int blocks = (n + kBlock - 1) / kBlock;
    std::vector<std::vector<std::pair<int, int>>> block_extra(blocks);
    parallelFor(0, blocks, [&](int b) {
      std::vector<int> within(r_count);
      const float* rows[D];
      for (int d = 0; d < D; ++d) rows[d] = cover.representatives.row(d);
      float query[D];
      for (int i = b * kBlock, end = std::min(n, i + kBlock); i < end; ++i) {
        for (int d = 0; d < D; ++d) query[d] = points.row(d)[i];
        const float reach = std::sqrt(owner_squared[i]) + cover.margin;
        const int found = withinInRows<D>(query, rows, r_count, reach * reach, within.data());
        for (int k = 0; k < found; ++k)
          if (within[k] != owner[i]) block_extra[b].push_back({i, within[k]});
      }
    });
    for (const auto& e : block_extra) extra.insert(extra.end(), e.begin(), e.end());
  }

  // Sect. 4.2 / Fig. 5: entries per representative, their exclusive scan (the offset table) and the permuted
  // database. A stable counting sort takes the place of the GPU's atomic counters + scan + key-value sort.
  cover.counts.assign(r_count, 0);
  for (int i = 0; i < n; ++i) ++cover.counts[owner[i]];
  for (const auto& [i, r] : extra) ++cover.counts[r];
  cover.offsets.assign(r_count + 1, 0);
  std::partial_sum(cover.counts.begin(), cover.counts.end(), cover.offsets.begin() + 1);
  const int slots = cover.offsets[r_count];
  cover.permuted_ids.resize(slots);
  cover.slot_distances.resize(slots);
  cover.radii.assign(r_count, 0.0f);
  cover.permuted.resize(slots);
  std::vector<int> cursor(cover.offsets.begin(), cover.offsets.end() - 1);
  const auto place = [&](int i, int r, float distance) {
    const int slot = cursor[r]++;
    cover.permuted_ids[slot] = i;
    cover.slot_distances[slot] = distance;
    cover.radii[r] = std::max(cover.radii[r], distance);
    for (int d = 0; d < D; ++d) cover.permuted.row(d)[slot] = points.row(d)[i];
  };
  // Ascending fixed point ids, merging each point's own list with its extra ones.
  std::size_t e = 0;
  for (int i = 0; i < n; ++i) {
    place(i, owner[i], std::sqrt(owner_squared[i]));
    if (e == extra.size() || extra[e].first != i) continue;
    const Eigen::Matrix<float, D, 1> x = points.point(i);
    for (; e < extra.size() && extra[e].first == i; ++e)
      place(i, extra[e].second, std::sqrt(squaredDistance<D>(x.data(), cover.representatives, extra[e].second)));
  }
  // Each list sorted by (distance to its representative, id), so a query can confine the scan of its list to the
  // slots the triangle inequality leaves possible, |d(q, r) - d(x, r)| <= d(q, x) (Cayton's pruning, used here
  // inside the one list of the one-shot search; the answer stays the one-shot's, see searchBlock).
  parallelFor(0, r_count, [&](int r) {
    const int begin = cover.offsets[r], end = cover.offsets[r + 1];
    std::vector<std::pair<float, int>> entries(end - begin);
    for (int slot = begin; slot < end; ++slot)
      entries[slot - begin] = {cover.slot_distances[slot], cover.permuted_ids[slot]};
    std::sort(entries.begin(), entries.end());
    for (int slot = begin; slot < end; ++slot) {
      const auto [distance, i] = entries[slot - begin];
      cover.slot_distances[slot] = distance;
      cover.permuted_ids[slot] = i;
      for (int d = 0; d < D; ++d) cover.permuted.row(d)[slot] = points.row(d)[i];
    }
  });
  return cover;
}

namespace search_detail {
namespace {

template <int D>
class RandomBallCoverSearch final : public NearestNeighbourSearch<D> {
 public:
  using typename NearestNeighbourSearch<D>::Point;
  RandomBallCoverSearch(bool exact, int representatives, std::uint64_t seed, float overlap)
      : exact_(exact), representatives_(representatives), seed_(seed), overlap_(exact ? 0.0f : overlap) {}
  std::string name() const override { return exact_ ? "rbc-exact" : "rbc-approx"; }
  bool exact() const override { return exact_; }
  const RandomBallCover<D>& cover() const { return cover_; }

 protected:
  void buildIndex() override {
    const int n = this->size();
    const int r = representatives_ > 0 ? std::min(representatives_, n) : defaultRepresentativeCount(n);
    cover_ = buildRandomBallCover<D>(this->points(), r, seed_, overlap_);
  }

  void searchBlock(std::span<const Point> queries, int begin, int end, int k, float max_squared,
                   Neighbour* out) const override {
    const int r_count = cover_.size();
    if (k == 1 && !exact_) {
      // The ICP case of the one-shot approximate search (Fig. 3(e), 3(f)): the nearest representative by a fused
      // 1-NN scan, then the nearest entry of its list.
      for (int q = begin; q < end; ++q) {
        if (!this->finiteQuery(queries[q])) continue;
        const float* query = queries[q].data();
        const NearestInRange rep = nearestInRange<D>(query, cover_.representatives, 0, r_count,
                                                     std::numeric_limits<float>::infinity());
        if (rep.position < 0) continue;
        const NearestInRange nearest = nearestInList(query, rep.position, rep.squared_distance, -1, max_squared);
        if (nearest.position >= 0) out[q - begin] = {cover_.permuted_ids[nearest.position], nearest.squared_distance};
      }
      return;
    }
    std::vector<float> rep_squared(r_count), rep_distance(exact_ ? r_count : 0), sorted(k > 1 ? r_count : 0);
    for (int q = begin; q < end; ++q) {
      if (!this->finiteQuery(queries[q])) continue;
      const float* query = queries[q].data();
      KBest best(out + static_cast<std::size_t>(q - begin) * k, k, max_squared);
      // First tier (Fig. 3(e)): the nearest representative, by brute force over the representatives.
      squaredDistances<D>(query, cover_.representatives, 0, r_count, rep_squared.data());
      const int nearest = argMin(rep_squared.data(), r_count);
      // Second tier (Fig. 3(f)): a scan of its contiguous list in the permuted database (Sect. 4.2).
      scanList(query, nearest, best);
      if (exact_) searchRemainingLists(query, nearest, k, rep_squared, rep_distance, sorted, best);
    }
  }

  /// The same answers as searchBlock(k = 1), bit for bit, with the query's state of the previous call (seed 000's
  /// ICP asks the same queries again after a small pose update, Sect. 4.1). Both tiers use the triangle inequality
  /// on the query's displacement delta since their anchor (where that tier last ran), with a relative 1e-5 slack
  /// that covers float rounding of all the distances:
  ///  - first tier: with d1 <= d2 the distances to the nearest and the second nearest representative at the anchor,
  ///    every other representative is at least d2 - delta away and the remembered one at most d1 + delta, so when
  ///    d1 + 2 delta < d2 the nearest representative is still the remembered one, and strictly: the full scan
  ///    would return it too (kept as the squared room for delta, room());
  ///  - second tier, same list: with s1 the distance of the answer at the list's anchor and s2 a lower bound on
  ///    every other entry's there, s1 + 2 delta < s2 leaves the answer the strict nearest of the list, so the scan
  ///    is skipped and only its distance is computed; otherwise the list is scanned (nearestInListWithGap), the
  ///    previous answer giving the first bound.
  bool usesMemory() const override { return !exact_; }
  typename NearestNeighbourSearch<D>::MemoryReuse searchBlockWithMemory(std::span<const Point> queries, int begin,
                                                                        int end, float max_squared,
                                                                        SearchMemory& memory,
                                                                        Neighbour* out) const override {
    const int r_count = cover_.size();
    const float* representative_rows[D];
    for (int d = 0; d < D; ++d) representative_rows[d] = cover_.representatives.row(d);
    typename NearestNeighbourSearch<D>::MemoryReuse reuse_count;
    for (int q = begin; q < end; ++q) {
      if (!this->finiteQuery(queries[q])) {
        memory.representative[q] = -1;
        memory.previous[q] = -1;
        continue;
      }
      const float* query = queries[q].data();
      float* anchor = memory.anchor.data() + static_cast<std::size_t>(q) * D;
      int r = memory.representative[q];
      bool reuse = false;
      if (r >= 0) reuse = squaredDisplacement(query, anchor) < memory.room[q];
      float rep_squared;
      if (reuse) {
        rep_squared = squaredDistance<D>(query, cover_.representatives, r);
        ++reuse_count.representatives;
      } else {
        const NearestTwo two = nearestTwoInRows<D>(query, representative_rows, r_count);
        if (two.position != r) memory.previous[q] = -1;  // the previous answer is not in this list
        r = two.position;
        memory.representative[q] = r;
        if (r < 0) continue;
        for (int d = 0; d < D; ++d) anchor[d] = query[d];
        memory.room[q] = room(std::sqrt(two.first), std::sqrt(two.second));
        rep_squared = two.first;
      }
      // Second tier. previous >= 0: the answer of the last scan of this same list, at list_anchor.
      const int previous = memory.previous[q];
      float* list_anchor = memory.list_anchor.data() + static_cast<std::size_t>(q) * D;
      float moved_squared = 0.0f;
      if (previous >= 0) {
        moved_squared = squaredDisplacement(query, list_anchor);
        if (moved_squared < memory.list_room[q]) {
          const float squared = squaredDistance<D>(query, cover_.permuted, previous);
          if (squared <= max_squared) out[q] = {cover_.permuted_ids[previous], squared};
          ++reuse_count.answers;
          continue;
        }
      }
      // The scan's window is widened by twice the last displacement, so that a next step no longer than this one
      // can skip it (ICP's steps shrink).
      const ListAnswer answer =
          nearestInListWithGap(query, r, rep_squared, previous, max_squared, 2.0f * std::sqrt(moved_squared));
      memory.previous[q] = answer.nearest.position;
      if (answer.nearest.position < 0) continue;
      for (int d = 0; d < D; ++d) list_anchor[d] = query[d];
      memory.list_room[q] = room(std::sqrt(answer.nearest.squared_distance), answer.others);
      out[q] = {cover_.permuted_ids[answer.nearest.position], answer.nearest.squared_distance};
    }
    return reuse_count;
  }

 private:
  static float squaredDisplacement(const float* query, const float* anchor) {
    float squared = 0.0f;
    for (int d = 0; d < D; ++d) {
      const float t = query[d] - anchor[d];
      squared += t * t;
    }
    return squared;
  }

  /// How far (squared) a query may move from where a set's nearest lay at distance `near`, every other member at
  /// least `far`, before another member could be as near: ((far - near) / 2)^2 by the triangle inequality, less a
  /// relative 1e-5 that covers the float rounding of these distances and of the squared displacement; -1 (never)
  /// on a tie.
  static float room(double near, double far) {
    const double half = 0.5 * (far - near - 1e-5 * (near + far) - 1e-30);
    return half > 0.0 ? static_cast<float>(half * half * (1.0 - 1e-5)) : -1.0f;
  }

  /// A first bound b^2 on the squared distance of list r's answer: that of slot `hint` of list r, or the least of
  /// ~8 entries around s_x = d(q, r) = dq.
  float firstBound(const float* query, int r, float dq, int hint) const {
    if (hint >= 0) return squaredDistance<D>(query, cover_.permuted, hint);
    const int b = cover_.offsets[r], e = cover_.offsets[r + 1];
    constexpr int kWindow = 8;
    int p, unused;
    countBounds(cover_.slot_distances.data() + b, e - b, dq, dq, &p, &unused);
    p += b;
    const int hi = std::min(e, std::max(b, p - kWindow / 2) + kWindow), lo = std::max(b, hi - kWindow);
    float bound = std::numeric_limits<float>::infinity();
    for (int slot = lo; slot < hi; ++slot) bound = std::min(bound, squaredDistance<D>(query, cover_.permuted, slot));
    return bound;
  }

  /// The slots [*lo, *hi) of list r whose s_x lies within `reach` of dq (widened by a relative 1e-5 so float
  /// rounding never excludes an entry): every other entry is farther than `reach` from the query.
  void window(int r, float dq, float reach, int* lo, int* hi) const {
    const int b = cover_.offsets[r], e = cover_.offsets[r + 1];
    *lo = b;
    *hi = e;
    if (!(reach < std::numeric_limits<float>::infinity())) return;
    const float slack = 1e-5f * (dq + reach + cover_.radii[r]) + 1e-30f;
    countBounds(cover_.slot_distances.data() + b, e - b, dq - reach - slack, dq + reach + slack, lo, hi);
    *lo += b;
    *hi += b;
  }

  /// Second tier of the one-shot search (Fig. 3(f)): the nearest entry of list r within max_squared, the lowest id
  /// on ties -- exactly what a scan of the whole list returns -- as {slot, squared distance}, or {-1, +inf}. The
  /// list is sorted by the entries' distance s_x to r; for an entry x, |d(q, r) - s_x| <= d(q, x) (triangle
  /// inequality), so with a first bound b^2 on the answer only the slots with s_x in [d(q, r) - b, d(q, r) + b] can
  /// hold it or a tie; they are contiguous (counted in one vector pass, countBounds) and scanned by the id-tie kernel
  /// with the limit min(b^2, max).
  NearestInRange nearestInList(const float* query, int r, float rep_squared, int hint, float max_squared) const {
    if (cover_.offsets[r] == cover_.offsets[r + 1]) return {};
    const float dq = std::sqrt(rep_squared);
    const float limit = std::min(firstBound(query, r, dq, hint), max_squared);
    int lo, hi;
    window(r, dq, std::sqrt(limit), &lo, &hi);
    if (lo == hi) return {};
    const float* rows[D];
    for (int d = 0; d < D; ++d) rows[d] = cover_.permuted.row(d) + lo;
    NearestInRange nearest = nearestByIdInRows<D>(query, rows, cover_.permuted_ids.data() + lo, hi - lo, limit);
    if (nearest.position >= 0) nearest.position += lo;
    return nearest;
  }

  /// nearestInList's answer, and `others`: a lower bound on the distance (not squared) from the query to every
  /// other entry of the list (0 when there is none to give). The window is that of nearestInList widened by
  /// `margin`, and scanned for the nearest two: every entry outside it is farther than its reach, so others =
  /// min(second nearest inside, reach). A unique nearest is the answer; on a tie the id-tie kernel decides.
  struct ListAnswer {
    NearestInRange nearest;
    float others = 0.0f;
  };
  ListAnswer nearestInListWithGap(const float* query, int r, float rep_squared, int hint, float max_squared,
                                  float margin) const {
    if (cover_.offsets[r] == cover_.offsets[r + 1]) return {};
    const float dq = std::sqrt(rep_squared);
    const float limit = std::min(firstBound(query, r, dq, hint), max_squared);
    const float reach = std::sqrt(limit) + margin;
    int lo, hi;
    window(r, dq, reach, &lo, &hi);
    if (lo == hi) return {};
    const float* rows[D];
    for (int d = 0; d < D; ++d) rows[d] = cover_.permuted.row(d) + lo;
    const NearestTwo two = nearestTwoInRows<D>(query, rows, hi - lo);
    if (!(two.first <= limit)) return {};
    ListAnswer answer;
    answer.others = std::min(std::sqrt(two.second), reach);
    if (two.first < two.second) {
      answer.nearest = {two.position + lo, two.first};
    } else {
      answer.nearest = nearestByIdInRows<D>(query, rows, cover_.permuted_ids.data() + lo, hi - lo, limit);
      if (answer.nearest.position >= 0) answer.nearest.position += lo;
      answer.others = 0.0f;  // a tie: the answer is not the strict nearest, so it is never kept without a scan
    }
    return answer;
  }

  void scanList(const float* query, int r, KBest& best) const {
    scanRange<D>(query, cover_.permuted, cover_.offsets[r], cover_.offsets[r + 1], cover_.permuted_ids.data(), best);
  }

  /// Cayton's exact search: every other list that may hold a point within the current bound is scanned. With
  /// gamma_1 the distance to the nearest representative and `bound` an upper bound on the k-th neighbour
  /// distance, list r is skipped when (i) its ball cannot reach: d(q, r) - psi_r > bound, or (ii) d(q, r) >
  /// 2 bound + gamma_1, since a point x of list r is no farther from r than from the query's nearest
  /// representative, so d(x, r) <= d(x, q) + gamma_1 and d(q, r) <= 2 d(q, x) + gamma_1 (Cayton's "3 gamma" rule
  /// for k = 1). The bound starts as the k-th smallest representative distance (representatives are fixed points)
  /// and shrinks as lists are scanned. Tests are loosened by a relative 1e-5 so float rounding never prunes a list
  /// holding a true neighbour or a tie.
  void searchRemainingLists(const float* query, int nearest, int k, const std::vector<float>& rep_squared,
                            std::vector<float>& rep_distance, std::vector<float>& sorted, KBest& best) const {
    const int r_count = cover_.size();
    for (int r = 0; r < r_count; ++r) rep_distance[r] = std::sqrt(rep_squared[r]);
    const float gamma_1 = rep_distance[nearest];
    float gamma_k = std::numeric_limits<float>::infinity();
    if (k == 1) {
      gamma_k = gamma_1;
    } else if (k <= r_count) {
      std::copy(rep_distance.begin(), rep_distance.end(), sorted.begin());
      std::nth_element(sorted.begin(), sorted.begin() + (k - 1), sorted.end());
      gamma_k = sorted[k - 1];
    }
    for (int r = 0; r < r_count; ++r) {
      if (r == nearest || cover_.counts[r] == 0) continue;
      const float bound = std::min(std::sqrt(best.bound()), gamma_k);
      const float d = rep_distance[r];
      const float slack = 1e-5f * (d + cover_.radii[r] + bound + gamma_1);
      if (d - cover_.radii[r] > bound + slack) continue;
      if (d > 2.0f * bound + gamma_1 + slack) continue;
      scanList(query, r, best);
    }
  }

  bool exact_;
  int representatives_;
  std::uint64_t seed_;
  float overlap_;
  RandomBallCover<D> cover_;
};

}  // namespace

template <int D>
std::unique_ptr<NearestNeighbourSearch<D>> makeRandomBallCoverSearch(bool exact, int representatives,
                                                                     std::uint64_t seed, float overlap) {
  return std::make_unique<RandomBallCoverSearch<D>>(exact, representatives, seed, overlap);
}

}  // namespace search_detail

#define RGBDSLAM_RBC_INSTANTIATE(D)                                                                          \
  template RandomBallCover<D> buildRandomBallCover<D>(const SoaPoints<D>&, int, std::uint64_t, float);       \
  template std::unique_ptr<NearestNeighbourSearch<D>> search_detail::makeRandomBallCoverSearch<D>(bool, int, \
                                                                                                  std::uint64_t, float);
RGBDSLAM_SEARCH_DIMENSIONS(RGBDSLAM_RBC_INSTANTIATE)

}  // namespace rgbdslam
