#pragma once
// Feature-initialised trackers (seed 003 Sect. III-C): MSAC + Horn on matched keypoints gives T*, which
// seeds the projective point-to-plane ICP ("features+icp", ORB; "features+icp-sift"), or is the estimate
// itself ("features"). Where the features fail (no texture, no depth at the keypoints) ICP starts from the
// motion prior as in the plain tracker; where ICP fails after a valid feature estimate, that estimate stands.
#include <memory>

#include "rgbdslam/odometry/features.h"
#include "rgbdslam/odometry/frame_to_frame.h"

namespace rgbdslam {

struct FeaturePrepared {
  FramePyramid pyramid;  ///< empty for "features" (no ICP)
  FeatureFrame features;
};

class FeatureIcpTracker final : public FrameToFrameTracker<FeaturePrepared> {
 public:
  /// refine_with_icp = false: the "features" tracker.
  FeatureIcpTracker(const TrackerConfig& config, const PinholeCamera& camera, bool refine_with_icp);
  bool usesColour() const override { return true; }

 private:
  FeaturePrepared prepare(const RgbdFrame& frame) const override;
  AlignmentOutcome align(const FeaturePrepared& current, const FeaturePrepared& reference,
                         const Eigen::Isometry3d& T_ref_cur_init) const override;
  bool refine_with_icp_;
};

/// Information of a point-to-point fit, sum [I, -q^]^T [I, -q^] / rmse^2 over the inlier points q (already in
/// the target frame), twist order (rho, phi) like TrackingResult::information. rmse is floored at 1 mm.
Matrix6d pointToPointInformation(const std::vector<Eigen::Vector3d>& target_points, double rmse);

/// The tracker for "features", "features+icp" or "features+icp-sift"; nullptr for any other name.
std::unique_ptr<Tracker> makeFeatureTracker(const TrackerConfig& config, const PinholeCamera& camera);
/// Those names, for trackerNames().
std::vector<std::string> featureTrackerNames();

}  // namespace rgbdslam
