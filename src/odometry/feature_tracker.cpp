#include "rgbdslam/odometry/feature_tracker.h"

#include <algorithm>

namespace rgbdslam {

namespace {
/// Feature estimates with at least this many times FeatureOptions::min_inliers inliers seed ICP alone.
constexpr int kStrongFeatureInliers = 3;
}  // namespace

Matrix6d pointToPointInformation(const std::vector<Eigen::Vector3d>& target_points, double rmse) {
  Matrix6d info = Matrix6d::Zero();
  for (const auto& q : target_points) {
    const Matrix36d J = se3::pointJacobian(q);
    info += J.transpose() * J;
  }
  const double sigma = std::max(rmse, 1e-3);
  return info / (sigma * sigma);
}

FeatureIcpTracker::FeatureIcpTracker(const TrackerConfig& config, const PinholeCamera& camera, bool refine_with_icp)
    : FrameToFrameTracker(config, camera), refine_with_icp_(refine_with_icp) {
  validate(config_.robust.features);
}

FeaturePrepared FeatureIcpTracker::prepare(const RgbdFrame& frame) const {
  FeaturePrepared p;
  if (refine_with_icp_) p.pyramid = buildFramePyramid(frame.depth, camera_, config_.pyramid);
  p.features = extractFeatures(frame, camera_, config_.robust.features);
  return p;
}

AlignmentOutcome FeatureIcpTracker::align(const FeaturePrepared& current, const FeaturePrepared& reference,
                                          const Eigen::Isometry3d& T_ref_cur_init) const {
  const FeatureOptions& fo = config_.robust.features;
  const std::vector<FeatureMatch> matches = matchFeatures(current.features, reference.features, fo);
  std::vector<Eigen::Vector3d> src, dst;
  for (const auto& m : matches) {
    src.push_back(current.features.points[m.current]);
    dst.push_back(reference.features.points[m.reference]);
  }
  const RansacResult f = ransacRigid(src, dst, fo);
  AlignmentOutcome feature_outcome;
  feature_outcome.valid = f.valid;
  feature_outcome.T_ref_cur = f.T_dst_src;
  feature_outcome.inlier_ratio = f.inlier_ratio;
  feature_outcome.rmse = f.rmse;
  feature_outcome.iterations = f.iterations;
  if (f.valid) {
    std::vector<Eigen::Vector3d> moved;
    for (int i : f.inliers) moved.push_back(f.T_dst_src * src[i]);
    feature_outcome.information = pointToPointInformation(moved, f.rmse);
  } else {
    feature_outcome.failure = fmt::format("features: {} ({} / {} keypoints with depth, {} matches)", f.failure,
                                          current.features.size(), reference.features.size(), matches.size());
  }
  if (!refine_with_icp_) return feature_outcome;
  // Sect. III-C: T* from the features is the initial estimate of point-to-plane ICP. A weak feature estimate
  // (few inliers: texture-poor views, repeated patterns) may be wrong, so then ICP also runs from the motion
  // prior and the better-supported result (valid, then higher inlier ratio) is kept.
  auto icpFrom = [&](const Eigen::Isometry3d& seed) {
    const IcpResult icp = alignProjectivePointToPlane(current.pyramid, reference.pyramid, seed, config_.icp);
    return AlignmentOutcome{icp.T_target_source, icp.valid,      icp.failure,    icp.inlier_ratio,
                            icp.rmse,            icp.iterations, icp.information};
  };
  if (!f.valid) {
    AlignmentOutcome out = icpFrom(T_ref_cur_init);
    if (!out.valid) out.failure += "; " + feature_outcome.failure;
    return out;
  }
  AlignmentOutcome out = icpFrom(f.T_dst_src);
  if (int(f.inliers.size()) < kStrongFeatureInliers * fo.min_inliers) {
    const AlignmentOutcome from_prior = icpFrom(T_ref_cur_init);
    if (from_prior.valid && (!out.valid || from_prior.inlier_ratio > out.inlier_ratio)) out = from_prior;
  }
  return out.valid ? out : feature_outcome;  // ICP failed from every seed: the feature estimate stands
}

std::vector<std::string> featureTrackerNames() { return {"features", "features+icp", "features+icp-sift"}; }

std::unique_ptr<Tracker> makeFeatureTracker(const TrackerConfig& config, const PinholeCamera& camera) {
  if (config.name == "features") return std::make_unique<FeatureIcpTracker>(config, camera, false);
  if (config.name == "features+icp") return std::make_unique<FeatureIcpTracker>(config, camera, true);
  if (config.name == "features+icp-sift") {
    TrackerConfig sift = config;
    sift.robust.features.detector = "sift";
    return std::make_unique<FeatureIcpTracker>(sift, camera, true);
  }
  return nullptr;
}

}  // namespace rgbdslam
