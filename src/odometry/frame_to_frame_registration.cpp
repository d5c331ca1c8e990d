#include "rgbdslam/odometry/frame_to_frame_registration.h"

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"

namespace rgbdslam {

bool configureRegistrationTracker(const std::string& name, RegistrationOptions& o) {
  if (name == "gicp" || name == "nicp") {
    o.metric = name == "gicp" ? RegistrationMetric::Generalized : RegistrationMetric::Nicp;
    o.solver = RegistrationSolver::GaussNewton;
    o.search = "kdtree";
    return true;
  }
  static const std::pair<const char*, int> kFamilies[] = {
      {"icp-p2l-lm-", 2}, {"icp-p2l-", 1}, {"icp-p2p-", 0}, {"icp-photogeo-", 3}};
  for (const auto& [prefix, kind] : kFamilies) {
    const std::string p(prefix);
    if (name.rfind(p, 0) != 0) continue;
    const std::string nn = name.substr(p.size());
    if (nn != "bf" && nn != "kdtree" && nn != "rbc-exact" && nn != "rbc-approx") return false;
    o.search = nn;
    switch (kind) {
      case 0:
        o.metric = RegistrationMetric::PointToPoint;
        o.solver = RegistrationSolver::Horn;
        break;
      case 1:
        o.metric = RegistrationMetric::PointToPlane;
        o.solver = RegistrationSolver::GaussNewton;
        break;
      case 2:
        o.metric = RegistrationMetric::PointToPlane;
        o.solver = RegistrationSolver::LevenbergMarquardt;
        break;
      default:  // seed 000: point-to-point Horn with correspondences in the photogeometric space, alpha 0.8
        o.metric = RegistrationMetric::PointToPoint;
        o.solver = RegistrationSolver::Horn;
        if (o.alpha <= 0.0f) o.alpha = 0.8f;
        break;
    }
    return true;
  }
  return false;
}

FrameToFrameRegistrationTracker::FrameToFrameRegistrationTracker(const TrackerConfig& config,
                                                                 const PinholeCamera& camera)
    : config_(config), camera_(camera.ideal()), motion_(config.motion_model) {
  if (!camera_.valid()) fail("tracker '{}': invalid camera intrinsics", config.name);
  validate(config_.registration);
  validate(config_.landmarks);
}

TrackingResult FrameToFrameRegistrationTracker::track(const RgbdFrame& frame) {
  TrackingResult result;
  Timer timer;
  PyramidOptions pyramid = config_.pyramid;
  pyramid.levels = 1;  // only full-resolution normals are needed
  const FramePyramid level0 = buildFramePyramid(frame.depth, camera_, pyramid);
  const Landmarks landmarks = extractLandmarks(level0.levels[0].depth, frame.colour, camera_, config_.landmarks);
  RegistrationCloud cloud = makeRegistrationCloud(landmarks, level0.levels[0].normals);
  result.stage_ms.emplace_back("preprocess", timer.elapsedMs());

  if (!reference_) {
    result.T_world_cam = Eigen::Isometry3d::Identity();
    result.stage_ms.emplace_back("track", 0.0);
  } else {
    timer.reset();
    const Eigen::Isometry3d T_world_predicted = motion_.predict(frame.timestamp);
    const Eigen::Isometry3d T_ref_cur_init = T_world_reference_.inverse() * T_world_predicted;
    const RegistrationResult reg = registerClouds(cloud, *reference_, T_ref_cur_init, config_.registration);
    result.stage_ms.emplace_back("track", timer.elapsedMs());
    result.iterations = reg.iterations;
    result.inlier_ratio = reg.inlier_ratio;
    result.rmse = reg.rmse;
    result.information = reg.information;
    if (reg.valid && reg.inlier_ratio >= config_.min_inlier_ratio) {
      result.T_world_cam = T_world_reference_ * reg.T_target_source;
    } else {
      result.tracked = false;
      result.message = reg.valid ? "inlier ratio " + std::to_string(reg.inlier_ratio) + " below threshold"
                                 : reg.failure;
      result.T_world_cam = T_world_predicted;
    }
  }
  motion_.update(frame.timestamp, result.T_world_cam);
  consecutive_failures_ = result.tracked ? 0 : consecutive_failures_ + 1;
  if (result.tracked || consecutive_failures_ > kMaxKeptReferenceFailures) {
    reference_ = std::move(cloud);
    T_world_reference_ = result.T_world_cam;
  }
  return result;
}

}  // namespace rgbdslam
