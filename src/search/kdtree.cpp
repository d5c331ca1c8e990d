// Exact k-d tree backend on nanoflann (Blanco & Rai), reading the SoA fixed points in place. The metric and the
// result set are our own so distances are squaredDistance()'s and ties break towards the lower index, making
// the result identical to brute force.
#include <nanoflann.hpp>

#include <cmath>
#include <cstdint>
#include <memory>

#include "backends.h"
#include "scan.h"

namespace rgbdslam::search_detail {
namespace {

template <int D>
struct SoaAdaptor {
  const SoaPoints<D>* points = nullptr;
  std::size_t kdtree_get_point_count() const { return static_cast<std::size_t>(points->size()); }
  float kdtree_get_pt(std::uint32_t i, std::size_t d) const { return points->row(static_cast<int>(d))[i]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;  // let nanoflann compute it
  }
};

/// nanoflann metric interface around squaredDistance().
template <int D>
struct SoaMetric {
  using ElementType = float;
  using DistanceType = float;
  const SoaAdaptor<D>& source;
  explicit SoaMetric(const SoaAdaptor<D>& s) : source(s) {}
  float evalMetric(const float* a, std::uint32_t b, std::size_t) const {
    return squaredDistance<D>(a, *source.points, static_cast<int>(b));
  }
  float accum_dist(float a, float b, std::size_t) const { return (a - b) * (a - b); }
};

/// nanoflann result-set interface around KBest. nanoflann only offers points strictly closer than worstDist(),
/// so worstDist() is the bound's next float up: a tie with the current k-th can still win on index.
struct KBestResultSet {
  using DistanceType = float;
  KBest& best;
  bool addPoint(float distance, std::uint32_t index) {
    best.offer(static_cast<int>(index), distance);
    return true;
  }
  float worstDist() const { return nextFloatUp(best.bound()); }
  bool full() const { return best.full(); }
};

template <int D>
class KdTreeSearch final : public NearestNeighbourSearch<D> {
 public:
  using typename NearestNeighbourSearch<D>::Point;
  using Tree = nanoflann::KDTreeSingleIndexAdaptor<SoaMetric<D>, SoaAdaptor<D>, D, std::uint32_t>;
  explicit KdTreeSearch(int leaf_size) : leaf_size_(leaf_size) {}
  std::string name() const override { return "kdtree"; }

 protected:
  void buildIndex() override {
    adaptor_.points = &this->points();
    tree_ = std::make_unique<Tree>(D, adaptor_, nanoflann::KDTreeSingleIndexAdaptorParams(leaf_size_));
  }
  void searchBlock(std::span<const Point> queries, int begin, int end, int k, float max_squared,
                   Neighbour* out) const override {
    for (int q = begin; q < end; ++q) {
      if (!this->finiteQuery(queries[q])) continue;
      KBest best(out + static_cast<std::size_t>(q - begin) * k, k, max_squared);
      KBestResultSet result{best};
      tree_->findNeighbors(result, queries[q].data(), nanoflann::SearchParams());
    }
  }

 private:
  int leaf_size_;
  SoaAdaptor<D> adaptor_;  // the tree keeps a reference to it: this object is never moved (held by unique_ptr)
  std::unique_ptr<Tree> tree_;
};

}  // namespace

template <int D>
std::unique_ptr<NearestNeighbourSearch<D>> makeKdTree(int leaf_size) {
  return std::make_unique<KdTreeSearch<D>>(leaf_size);
}

#define RGBDSLAM_KDTREE_INSTANTIATE(D) template std::unique_ptr<NearestNeighbourSearch<D>> makeKdTree<D>(int);
RGBDSLAM_SEARCH_DIMENSIONS(RGBDSLAM_KDTREE_INSTANTIATE)

}  // namespace rgbdslam::search_detail
