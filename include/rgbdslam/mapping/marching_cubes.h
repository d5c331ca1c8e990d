#pragma once
// Marching cubes (Lorensen & Cline 1987) with a triangle table derived at start-up from the cube's faces
// rather than typed in: on each face the crossing edges are joined so that inside corners are separated
// (a rule that depends on the face alone, so neighbouring cubes agree and the surface is closed), the face
// segments are chained into loops, and each loop is oriented so its normal points to the outside (sdf > 0).
#include <array>
#include <cstdint>

namespace rgbdslam::mc {

/// Corner i of the unit cube sits at (i & 1, (i >> 1) & 1, (i >> 2) & 1).
/// Edge e joins corners kEdgeCorners[e][0] -> [1], which differ along axis kEdgeAxis[e].
extern const std::array<std::array<int, 2>, 12> kEdgeCorners;
extern const std::array<int, 12> kEdgeAxis;

struct CubeCase {
  int triangle_count = 0;
  std::array<std::int8_t, 36> edges{};  ///< 3 edges per triangle, counter-clockwise seen from outside
};

/// The triangulation of each of the 256 inside/outside patterns (bit i set: corner i has sdf < 0).
const std::array<CubeCase, 256>& cubeCases();

}  // namespace rgbdslam::mc
