#include "rgbdslam/odometry/frame_to_frame_registration.h"

#include <algorithm>
#include <optional>


namespace rgbdslam {

namespace {
/// The seed-000 trackers' d_max (docs/registration_benchmark.md, "Seed 000 on real data"), applied where the
/// configuration holds RegistrationOptions' generic one.
constexpr float kPhotogeometricMaxDistance = 0.02f;
/// Iterations of the coarse stage (generic d_max) before a tight gate refines (align()).
constexpr int kCoarseIterations = 5;
/// The seed-000 trackers' keyframe policy (TrackerConfig::keyframe_*): a new reference after 10 cm or 10 deg of
/// motion since the last one, or when fewer than 30 % of the landmarks find a pair against it.
constexpr double kKeyframeTranslation = 0.1, kKeyframeRotationDeg = 10.0, kKeyframeMinInlierRatio = 0.3;
}  // namespace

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
      default:
        // Seed 000: correspondences by 6-D nearest neighbours in the photogeometric space (Eq. 4, alpha 0.8) on
        // the random ball cover, minimised with the point-to-plane metric of Eq. 7 by a nonlinear (Gauss-Newton)
        // solver. Point-to-point (Eq. 6, Horn) is the paper's other choice; on real frames its random-sample
        // bias makes it 1.5-2x worse (docs/registration_benchmark.md), so point-to-plane is the default.
        o.metric = RegistrationMetric::PointToPlane;
        o.solver = RegistrationSolver::GaussNewton;
        if (o.alpha <= 0.0f) o.alpha = 0.8f;
        // Colour picks the neighbour among the points within d_max, so d_max is the geometric gate of the 6-D
        // match (Sect. 4.1's low-grade-pair rejection): 0.1 m admits colour matches far from the true point.
        if (o.max_distance == RegistrationOptions{}.max_distance) o.max_distance = kPhotogeometricMaxDistance;
        break;
    }
    return true;
  }
  return false;
}

void applyLandmarkTrackerDefaults(TrackerConfig& config) {
  if (config.name.rfind("icp-photogeo-", 0) != 0) return;
  // Frame to keyframe (docs/registration_benchmark.md, "keyframe reference"): registering against the last
  // keyframe instead of the previous frame removes most of the frame-to-frame drift (7scenes_500: 0.077 ->
  // 0.032 m). Applied where the configuration holds the generic frame-to-frame policy (0 / 0); a
  // keyframe_min_inlier_ratio of 1 makes every frame the reference again.
  const TrackerConfig generic;
  if (config.keyframe_translation == generic.keyframe_translation &&
      config.keyframe_rotation_deg == generic.keyframe_rotation_deg &&
      config.keyframe_min_inlier_ratio == generic.keyframe_min_inlier_ratio) {
    config.keyframe_translation = kKeyframeTranslation;
    config.keyframe_rotation_deg = kKeyframeRotationDeg;
    config.keyframe_min_inlier_ratio = kKeyframeMinInlierRatio;
  }
}

FrameToFrameRegistrationTracker::FrameToFrameRegistrationTracker(const TrackerConfig& config,
                                                                 const PinholeCamera& camera)
    : FrameToFrameTracker(config, camera) {
  applyLandmarkTrackerDefaults(config_);
  validate(config_.registration);
  validate(config_.landmarks);
}

LandmarkFrame FrameToFrameRegistrationTracker::prepare(const RgbdFrame& frame) const {
  PyramidOptions pyramid = config_.pyramid;
  pyramid.levels = 1;  // only full-resolution normals are needed
  const FramePyramid level0 = buildFramePyramid(frame.depth, camera_, pyramid);
  const PyramidLevel& l0 = level0.levels[0];
  LandmarkFrame prepared;
  prepared.moving =
      makeRegistrationCloud(extractLandmarks(l0.depth, frame.colour, camera_, config_.landmarks, &l0.normals), l0.normals);
  const LandmarkOptions& lo = config_.landmarks;
  if (lo.reference_count > 0 && lo.reference_count != lo.count) {
    LandmarkOptions fixed = lo;
    fixed.count = lo.reference_count;
    prepared.fixed = makeRegistrationCloud(extractLandmarks(l0.depth, frame.colour, camera_, fixed, &l0.normals), l0.normals);
  }
  return prepared;
}

AlignmentOutcome FrameToFrameRegistrationTracker::align(const LandmarkFrame& current, const LandmarkFrame& reference,
                                                        const Eigen::Isometry3d& T_ref_cur_init) const {
  RegistrationOptions o = config_.registration;
  const float coarse_gate = RegistrationOptions{}.max_distance;
  if (o.max_distance < coarse_gate && o.coarse_iterations == 0) {
    // A tight d_max (the seed-000 trackers' 2 cm) loses pairs when the motion prior is off by more than the gate
    // (fast motion, dropped frames): a few iterations with the generic 10 cm gate first bring the pose within
    // reach, then the tight gate refines it, on the same search structure (RegistrationOptions::coarse_*; the
    // coarse pose stands if the refinement fails).
    o.coarse_max_distance = coarse_gate;
    o.coarse_iterations = std::max(1, std::min(o.max_iterations, kCoarseIterations));
  }
  RegistrationResult r = registerClouds(current.moving, reference.fixedSet(), T_ref_cur_init, o,
                                          &reference.fixed_search);
  if (!r.valid && o.metric == RegistrationMetric::PointToPlane && o.alpha > 0.0f &&
      r.failure.rfind("degenerate", 0) == 0) {
    // Seed 000 Fig. 1's case: on a flat wall point-to-plane cannot see in-plane motion (J^T J is rank-deficient),
    // while the colour-matched pairs can; point-to-point (Eq. 6, Horn) on the same 6-D correspondences uses them.
    RegistrationOptions p2p = o;
    p2p.metric = RegistrationMetric::PointToPoint;
    p2p.solver = RegistrationSolver::Horn;
    const int failed_iterations = r.iterations;
    r = registerClouds(current.moving, reference.fixedSet(), T_ref_cur_init, p2p, &reference.fixed_search);
    r.iterations += failed_iterations;
  }
  return {r.T_target_source, r.valid, r.failure, r.inlier_ratio, r.rmse, r.iterations, r.information};
}

}  // namespace rgbdslam
