#include "rgbdslam/odometry/frame_to_frame_icp.h"

namespace rgbdslam {

FramePyramid FrameToFrameIcpTracker::prepare(const RgbdFrame& frame) const {
  return buildFramePyramid(frame.depth, camera_, config_.pyramid);
}

AlignmentOutcome FrameToFrameIcpTracker::align(const FramePyramid& current, const FramePyramid& reference,
                                               const Eigen::Isometry3d& T_ref_cur_init) const {
  const IcpResult icp = alignProjectivePointToPlane(current, reference, T_ref_cur_init, config_.icp);
  return {icp.T_target_source, icp.valid, icp.failure, icp.inlier_ratio, icp.rmse, icp.iterations, icp.information};
}

}  // namespace rgbdslam
