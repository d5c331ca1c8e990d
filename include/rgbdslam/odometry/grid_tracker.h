#pragma once
// The hypothesis-grid odometry of seed 001 as trackers: "grid" (the best grid cell, Sect. 3) and "grid+icp" (the
// winner seeds the projective point-to-plane ICP). Also the one-shot registration used to re-register a frame
// against a keyframe with a widened search (tracking recovery).
#include <string>

#include "rgbdslam/odometry/frame_to_frame.h"
#include "rgbdslam/odometry/hypothesis_grid.h"

namespace rgbdslam {

/// A frame prepared for grid registration: its depth pyramid (for ICP) and the grid features at options.level.
struct GridFrame {
  FramePyramid pyramid;
  GridFeatures features;
};

GridFrame prepareGridFrame(const DepthImage& depth, const PinholeCamera& camera, const PyramidOptions& pyramid,
                           const GridOptions& grid);

struct GridRegistration {
  Eigen::Isometry3d T_ref_cur = Eigen::Isometry3d::Identity();
  bool valid = false;
  std::string failure;
  double likelihood = 0;      ///< Eq. (1) at the grid winner, in (0, 1]: the score of the grid stage
  double grid_inlier_ratio = 0;  ///< arc-length share within GridOptions::inlier_distance at the grid winner
  GridSearchResult grid;
  bool refined = false;  ///< ICP ran and converged; T_ref_cur is then its result
  IcpResult icp;
  double inlier_ratio = 0;  ///< ICP's when refined, the grid's otherwise
};

/// Registers `current` onto `reference` by the grid centred on T_ref_cur_prediction, then (icp != nullptr) by
/// projective ICP from the winner. If ICP fails, the grid winner is returned with refined = false.
GridRegistration registerGrid(const GridFrame& current, const GridFrame& reference,
                              const Eigen::Isometry3d& T_ref_cur_prediction, const GridOptions& grid,
                              const ProjectiveIcpOptions* icp);

class GridTracker final : public FrameToFrameTracker<GridFrame> {
 public:
  /// refine_with_icp: "grid+icp"; otherwise "grid".
  GridTracker(const TrackerConfig& config, const PinholeCamera& camera, bool refine_with_icp);

 private:
  GridFrame prepare(const RgbdFrame& frame) const override;
  AlignmentOutcome align(const GridFrame& current, const GridFrame& reference,
                         const Eigen::Isometry3d& T_ref_cur_init) const override;
  bool refine_;
};

}  // namespace rgbdslam
