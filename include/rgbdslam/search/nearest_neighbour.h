#pragma once
// One interface for k-NN / 1-NN search over a fixed point set in D dimensions (3-D geometry, 6-D
// geometry + weighted normalised colour, seed 000 Eq. 4), with the backends of seed 000 Sect. 3.3 and 4.2:
//   "bf"         brute force, the reference;
//   "kdtree"     nanoflann's k-d tree (exact);
//   "rbc-exact"  Cayton's random ball cover with triangle-inequality pruning (exact);
//   "rbc-approx" the paper's one-shot approximate RBC: nearest representative, then a scan of its list.
// build() (the per-frame construction cost) and knn() (the per-iteration query cost) are separate calls.
#include <Eigen/Core>

#include <cstdint>
#include <limits>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace rgbdslam {

/// One search result: index into the fixed set and squared Euclidean distance.
struct Neighbour {
  int index = -1;  ///< -1: no neighbour in this slot
  float squared_distance = std::numeric_limits<float>::infinity();
  bool found() const { return index >= 0; }
};

/// Points in structure-of-arrays layout: coordinate d of point i is row(d)[i], each row padded to a multiple of
/// 16 floats. A scan over consecutive points is then one unit-stride SIMD loop per coordinate -- the CPU
/// counterpart of the coalesced, cache-friendly layout of seed 000 Sect. 4.2.
template <int D>
class SoaPoints {
 public:
  static_assert(D >= 1, "dimension must be positive");
  using Point = Eigen::Matrix<float, D, 1>;

  SoaPoints() = default;
  explicit SoaPoints(int size) { resize(size); }
  explicit SoaPoints(std::span<const Point> points) {
    resize(static_cast<int>(points.size()));
    for (int i = 0; i < size_; ++i) set(i, points[i]);
  }

  void resize(int size) {
    size_ = size;
    stride_ = (size + 15) / 16 * 16;
    data_.assign(static_cast<std::size_t>(stride_) * D, 0.0f);
  }
  int size() const { return size_; }
  bool empty() const { return size_ == 0; }
  const float* row(int d) const { return data_.data() + static_cast<std::size_t>(d) * stride_; }
  float* row(int d) { return data_.data() + static_cast<std::size_t>(d) * stride_; }
  Point point(int i) const {
    Point p;
    for (int d = 0; d < D; ++d) p[d] = row(d)[i];
    return p;
  }
  void set(int i, const Point& p) {
    for (int d = 0; d < D; ++d) row(d)[i] = p[d];
  }

 private:
  int size_ = 0;
  int stride_ = 0;
  std::vector<float> data_;
};

/// The one squared distance every backend uses (same operations in the same order), so exact backends agree
/// with brute force bit for bit and ties are real ties.
template <int D>
inline float squaredDistance(const float* query, const SoaPoints<D>& points, int i) {
  float acc = 0.0f;
  for (int d = 0; d < D; ++d) {
    const float t = query[d] - points.row(d)[i];
    acc += t * t;
  }
  return acc;
}

struct SearchOptions {
  int representatives = 0;  ///< RBC: number of representatives; 0 = round(sqrt(N)) (Cayton's rule, seed 000 Sect. 5); capped at N
  std::uint64_t seed = 0;   ///< RBC: seed of the random draw of representatives (same seed, same cover)
  int leaf_size = 10;       ///< k-d tree: maximum points per leaf
  /// rbc-approx only: list overlap (see buildRandomBallCover in random_ball_cover.h); 0 = the paper's partition.
  /// Queries whose nearest neighbour lies within overlap/2 times the median fixed-point-to-representative distance
  /// are answered exactly. rbc-exact ignores it (its lists must partition the set).
  float overlap = 0.0f;
  bool operator==(const SearchOptions&) const = default;
};

/// Per-query state that NearestNeighbourSearch::nearestWithMemory() carries from one call to the next (one ICP
/// iteration to the next). It never changes a result, only how fast it is found. Tied to one build() of one search:
/// used with another, or after a rebuild, or with a different number of queries, it is reset.
struct SearchMemory {
  std::uint64_t build_id = 0;  ///< the build() it belongs to (0: none)
  int dimension = 0;
  std::vector<float> anchor;         ///< D floats per query: where its first tier was last computed
  std::vector<int> representative;   ///< nearest representative at the anchor (-1: none yet)
  /// how far (squared) the query may move from the anchor while that representative stays the strict nearest
  std::vector<float> room;
  std::vector<int> previous;         ///< the last answer (rbc-approx: its slot in the permuted database), -1: none
  /// rbc-approx, second tier: D floats per query where its list was last scanned, and how far (squared) the query
  /// may move from there while the answer stays the strict nearest of the list.
  std::vector<float> list_anchor;
  std::vector<float> list_room;
  /// How many queries of the last call reused their representative, and how many their answer without scanning
  /// its list (for statistics and tests).
  int reused = 0;
  int answers_reused = 0;
  void clear() { *this = SearchMemory{}; }
};

template <int D>
class NearestNeighbourSearch {
 public:
  using Point = Eigen::Matrix<float, D, 1>;
  static constexpr float kNoLimit = std::numeric_limits<float>::infinity();

  virtual ~NearestNeighbourSearch() = default;
  /// The factory name: "bf", "kdtree", "rbc-exact", "rbc-approx".
  virtual std::string name() const = 0;
  /// False only for "rbc-approx".
  virtual bool exact() const { return true; }

  /// Copies the fixed points and builds the index, replacing any earlier one. Throws Error for an empty set or a
  /// non-finite point (naming its index).
  void build(std::span<const Point> points);
  void build(const std::vector<Point>& points) { build(std::span<const Point>(points)); }
  bool built() const { return built_; }
  int size() const { return points_.size(); }
  const SoaPoints<D>& points() const { return points_; }

  /// The k nearest fixed points of every query, in out[q * k + j], j = 0..k-1, ascending by (squared distance,
  /// index): exact backends break ties towards the lower index, exactly like brute force. Slots without a
  /// neighbour are {-1, +inf}: when k > size(), when fewer than k fixed points lie within max_distance (points
  /// farther than max_distance are rejected; equal is kept), and for a non-finite (NaN/inf) query, which gets no
  /// result rather than an exception so one bad point does not end a batch. Parallel over queries (TBB).
  /// Throws Error when not built, k < 1, or max_distance is negative or NaN.
  void knn(std::span<const Point> queries, int k, std::vector<Neighbour>& out, float max_distance = kNoLimit) const;
  std::vector<Neighbour> knn(std::span<const Point> queries, int k, float max_distance = kNoLimit) const {
    std::vector<Neighbour> out;
    knn(queries, k, out, max_distance);
    return out;
  }
  /// Exactly knn(queries, 1, out, max_distance), bit for bit, but rbc-approx may reuse state of the previous call
  /// in `memory` to skip work where it can prove the answer unchanged (ICP: the queries move little between
  /// iterations). Other backends ignore the memory.
  void nearestWithMemory(std::span<const Point> queries, SearchMemory& memory, std::vector<Neighbour>& out,
                         float max_distance = kNoLimit) const;
  /// 1-NN of every query (k = 1).
  std::vector<Neighbour> nearest(std::span<const Point> queries, float max_distance = kNoLimit) const {
    return knn(queries, 1, max_distance);
  }

 protected:
  /// Builds the backend's index over points().
  virtual void buildIndex() = 0;
  /// Fills out[(q - begin) * k ...] for the finite queries q in [begin, end); out is pre-filled with {-1, +inf}
  /// and non-finite queries must be left untouched (skip them with finiteQuery()).
  virtual void searchBlock(std::span<const Point> queries, int begin, int end, int k, float max_squared_distance,
                           Neighbour* out) const = 0;
  /// Whether nearestWithMemory() uses the memory (then searchBlockWithMemory must be overridden); else it is knn.
  virtual bool usesMemory() const { return false; }
  /// What a block of nearestWithMemory() took from the memory: queries that kept their representative, and
  /// queries that kept their answer without a list scan.
  struct MemoryReuse {
    int representatives = 0;
    int answers = 0;
  };
  /// nearestWithMemory()'s block: the queries [begin, end), answers into out[query index]. memory is sized for
  /// all queries and belongs to this build; only the entries of these queries may be touched.
  virtual MemoryReuse searchBlockWithMemory(std::span<const Point> queries, int begin, int end, float max_squared,
                                            SearchMemory& memory, Neighbour* out) const {
    (void)queries, (void)begin, (void)end, (void)max_squared, (void)memory, (void)out;
    return {};
  }
  static bool finiteQuery(const Point& q) { return q.allFinite(); }

 private:
  void checkQuery(int k, float max_distance) const;
  SoaPoints<D> points_;
  bool built_ = false;
  std::uint64_t build_id_ = 0;
};

/// "bf", "kdtree", "rbc-exact", "rbc-approx".
std::vector<std::string> searchBackendNames();

/// The scans (D = 3 and 6) run a vector kernel (Google Highway: SSE4, AVX2 or AVX-512, the best the CPU has,
/// chosen at run time), else a portable one; all give the same results bit for bit. Switching the vector kernel
/// off (process-wide) lets tests compare them.
bool searchVectorKernelsAvailable();
void setSearchVectorKernelsEnabled(bool enabled);
/// SIMD paths this CPU can run: "scalar" first, then those of "sse4", "avx2", "avx512" it supports.
std::vector<std::string> searchSimdPaths();
/// The path the scans take now ("scalar", "sse4", "avx2", "avx512"). The environment variable
/// RGBDSLAM_SIMD=auto|scalar|sse4|avx2|avx512 (core/simd.h's words) forces one at the first scan (process-wide:
/// it also selects the target of every other Highway-dispatched kernel); an unknown one is an Error, one the CPU
/// lacks is capped to the best it runs below it, as for the other kernels.
std::string searchSimdPath();
/// Forces a path like RGBDSLAM_SIMD ("auto" = the CPU's best). Throws Error for an unknown or unsupported path.
void setSearchSimdPath(const std::string& path);

/// A backend by name; throws Error naming the unknown backend and the valid names, or a bad option.
template <int D>
std::unique_ptr<NearestNeighbourSearch<D>> makeNearestNeighbourSearch(std::string_view name,
                                                                      const SearchOptions& options = {});

// Instantiated for D = 1..8 in src/search (add a dimension to RGBDSLAM_SEARCH_DIMENSIONS for more).
#define RGBDSLAM_SEARCH_DIMENSIONS(X) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8)
#define RGBDSLAM_SEARCH_DECLARE(D)                                  \
  extern template class NearestNeighbourSearch<D>;                  \
  extern template std::unique_ptr<NearestNeighbourSearch<D>>        \
  makeNearestNeighbourSearch<D>(std::string_view, const SearchOptions&);
RGBDSLAM_SEARCH_DIMENSIONS(RGBDSLAM_SEARCH_DECLARE)
#undef RGBDSLAM_SEARCH_DECLARE

}  // namespace rgbdslam
