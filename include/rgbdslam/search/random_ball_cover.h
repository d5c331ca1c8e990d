#pragma once
// The random ball cover data structure of seed 000 Sect. 4.2 / Fig. 5 (after Cayton 2012), shared by the
// exact ("rbc-exact") and the one-shot approximate ("rbc-approx") backends, exposed here so it can be inspected.
#include <cstdint>
#include <vector>

#include "rgbdslam/search/nearest_neighbour.h"

namespace rgbdslam {

template <int D>
struct RandomBallCover {
  /// Representative r is fixed point representative_ids[r]; their coordinates, for the first-tier scan.
  std::vector<int> representative_ids;
  SoaPoints<D> representatives;
  /// Fig. 5 "RBC meta information": the number of fixed points each representative manages, and their exclusive
  /// scan, with offsets[R] = N (more with overlap); the list of representative r is the slots [offsets[r], offsets[r + 1]).
  std::vector<int> counts;
  std::vector<int> offsets;
  /// Fig. 5 "permuted data base": slot -> fixed point id (the landmark ID column), and the coordinates in slot
  /// order, so every list is one contiguous run of memory. Within a list the entries ascend by (distance to the
  /// representative, id), so a query can confine its scan to an annulus (random_ball_cover.cpp, nearestInList).
  std::vector<int> permuted_ids;
  SoaPoints<D> permuted;
  /// Distance from each fixed point (by slot) to its representative (ascending within a list), and per
  /// representative the largest of them (Cayton's ball radius psi_r).
  std::vector<float> slot_distances;
  std::vector<float> radii;
  /// Overlap margin actually used (0: the paper's partition, every fixed point in exactly one list).
  float margin = 0.0f;

  int size() const { return static_cast<int>(representative_ids.size()); }
};

/// Seed 000 Sect. 3.3 / 4.2 construction: draws `representatives` distinct fixed points at random (a partial
/// Fisher-Yates shuffle driven by std::mt19937_64(seed): the same seed gives the same cover everywhere), assigns
/// every fixed point to its nearest representative by brute force in parallel (the landmark-to-representative
/// mapping; ties go to the lower representative), then counts, scans and scatters it into the permuted database
/// (a counting sort instead of the GPU's key-value sort), each list sorted by distance to its representative. Throws Error for an empty set or a
/// representative count outside [1, N].
/// overlap > 0 (an extension, not in the paper): a fixed point x also joins the list of every other representative
/// r with d(x, r) <= d(x, r_x) + margin, margin = overlap * (median distance of the fixed points to their own
/// representative); the one-shot search is then exact for every query whose nearest neighbour lies within
/// margin / 2 (triangle inequality), at the price of longer lists. Lists then hold sum(counts) >= N slots; a
/// point's first slot (in its own representative's list) still holds the distance to that one.
template <int D>
RandomBallCover<D> buildRandomBallCover(const SoaPoints<D>& points, int representatives, std::uint64_t seed,
                                        float overlap = 0.0f);

/// round(sqrt(n)), at least 1: Cayton's rule of thumb used throughout seed 000 Sect. 5.
int defaultRepresentativeCount(int n);

#define RGBDSLAM_RBC_DECLARE(D) \
  extern template RandomBallCover<D> buildRandomBallCover<D>(const SoaPoints<D>&, int, std::uint64_t, float);
RGBDSLAM_SEARCH_DIMENSIONS(RGBDSLAM_RBC_DECLARE)
#undef RGBDSLAM_RBC_DECLARE

}  // namespace rgbdslam
