#include "rgbdslam/odometry/grid_tracker.h"

namespace rgbdslam {

GridFrame prepareGridFrame(const DepthImage& depth, const PinholeCamera& camera, const PyramidOptions& pyramid,
                           const GridOptions& grid) {
  validate(grid);
  PyramidOptions po = pyramid;
  po.levels = std::max(po.levels, grid.level + 1);
  GridFrame f;
  f.pyramid = buildFramePyramid(depth, camera, po);
  const PyramidLevel& level = f.pyramid.levels.at(grid.level);
  // The filtered, range-clipped depth of the pyramid, so contours and ICP see the same surface.
  f.features = buildGridFeatures(level.depth, level.camera, grid);
  return f;
}

GridRegistration registerGrid(const GridFrame& current, const GridFrame& reference,
                              const Eigen::Isometry3d& T_ref_cur_prediction, const GridOptions& grid,
                              const ProjectiveIcpOptions* icp) {
  GridRegistration out;
  out.grid = searchHypothesisGrid(current.features, reference.features, T_ref_cur_prediction, grid);
  out.T_ref_cur = out.grid.T_ref_cur;
  out.likelihood = out.grid.likelihood;
  out.grid_inlier_ratio = out.inlier_ratio = out.grid.inlier_ratio;
  if (!out.grid.valid) {
    out.failure = "grid: " + out.grid.failure;
    // ICP may still succeed from the prediction on a frame without depth steps (e.g. a single wall).
  }
  if (icp) {
    out.icp = alignProjectivePointToPlane(current.pyramid, reference.pyramid, out.T_ref_cur, *icp);
    if (out.icp.valid) {
      out.refined = true;
      out.valid = true;
      out.failure.clear();
      out.T_ref_cur = out.icp.T_target_source;
      out.inlier_ratio = out.icp.inlier_ratio;
      return out;
    }
    if (out.grid.valid) out.failure = "icp after grid: " + out.icp.failure;
  }
  out.valid = out.grid.valid;
  return out;
}

GridTracker::GridTracker(const TrackerConfig& config, const PinholeCamera& camera, bool refine_with_icp)
    : FrameToFrameTracker(config, camera), refine_(refine_with_icp) {
  validate(config.grid);
}

GridFrame GridTracker::prepare(const RgbdFrame& frame) const {
  return prepareGridFrame(frame.depth, camera_, config_.pyramid, config_.grid);
}

AlignmentOutcome GridTracker::align(const GridFrame& current, const GridFrame& reference,
                                    const Eigen::Isometry3d& T_ref_cur_init) const {
  const GridRegistration r = registerGrid(current, reference, T_ref_cur_init, config_.grid, refine_ ? &config_.icp : nullptr);
  AlignmentOutcome a;
  a.T_ref_cur = r.T_ref_cur;
  a.valid = r.valid;  // an unrefined grid winner still beats the bare prediction
  a.failure = r.failure;
  a.inlier_ratio = r.inlier_ratio;
  if (r.refined) {
    a.rmse = r.icp.rmse;
    a.iterations = r.icp.iterations;
    a.information = r.icp.information;
  } else {
    a.rmse = r.grid.mean_distance;
    a.iterations = int(std::min<std::int64_t>(r.grid.hypotheses, 1 << 30));
  }
  return a;
}

}  // namespace rgbdslam
