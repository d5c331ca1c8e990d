#pragma once
// Internal constructors of the backends, used by the factory in nearest_neighbour.cpp.
#include <memory>

#include "rgbdslam/search/nearest_neighbour.h"

namespace rgbdslam::search_detail {

template <int D>
std::unique_ptr<NearestNeighbourSearch<D>> makeBruteForce();
template <int D>
std::unique_ptr<NearestNeighbourSearch<D>> makeKdTree(int leaf_size);
template <int D>
std::unique_ptr<NearestNeighbourSearch<D>> makeRandomBallCoverSearch(bool exact, int representatives,
                                                                     std::uint64_t seed, float overlap);

}  // namespace rgbdslam::search_detail
