#include "rgbdslam/odometry/frame_to_frame_icp.h"

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"

namespace rgbdslam {

FrameToFrameIcpTracker::FrameToFrameIcpTracker(const TrackerConfig& config, const PinholeCamera& camera)
    : config_(config), camera_(camera.ideal()), motion_(config.motion_model) {
  if (!camera_.valid()) fail("tracker '{}': invalid camera intrinsics", config.name);
}

TrackingResult FrameToFrameIcpTracker::track(const RgbdFrame& frame) {
  TrackingResult result;
  Timer timer;
  FramePyramid pyramid = buildFramePyramid(frame.depth, camera_, config_.pyramid);
  result.stage_ms.emplace_back("preprocess", timer.elapsedMs());

  if (!reference_) {  // the first frame defines the world frame
    result.T_world_cam = Eigen::Isometry3d::Identity();
    result.stage_ms.emplace_back("track", 0.0);
  } else {
    timer.reset();
    const Eigen::Isometry3d T_world_predicted = motion_.predict(frame.timestamp);
    const Eigen::Isometry3d T_ref_cur_init = T_world_reference_.inverse() * T_world_predicted;
    const IcpResult icp = alignProjectivePointToPlane(pyramid, *reference_, T_ref_cur_init, config_.icp);
    result.stage_ms.emplace_back("track", timer.elapsedMs());
    result.iterations = icp.iterations;
    result.inlier_ratio = icp.inlier_ratio;
    result.rmse = icp.rmse;
    result.information = icp.information;
    if (icp.valid && icp.inlier_ratio >= config_.min_inlier_ratio) {
      result.T_world_cam = T_world_reference_ * icp.T_target_source;
    } else {
      // Keep going on the prediction: a failed frame must never end the run or emit a NaN pose.
      result.tracked = false;
      result.message = icp.valid ? "inlier ratio " + std::to_string(icp.inlier_ratio) + " below threshold"
                                 : icp.failure;
      result.T_world_cam = T_world_predicted;
    }
  }
  motion_.update(frame.timestamp, result.T_world_cam);
  // After a failure the last good frame stays the reference (a blank or corrupt frame must not poison the
  // next registration), unless failures persist: then the scene has changed and the new frame takes over.
  consecutive_failures_ = result.tracked ? 0 : consecutive_failures_ + 1;
  if (result.tracked || consecutive_failures_ > kMaxKeptReferenceFailures) {
    reference_ = std::move(pyramid);
    T_world_reference_ = result.T_world_cam;
  }
  return result;
}

}  // namespace rgbdslam
