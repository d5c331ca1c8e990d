#pragma once
// Frame-to-frame trackers built on the registration engine (seed 000 Sect. 3-4, seed 003 Sect. III): each
// frame's landmarks (with normals from the organised depth) are registered onto the previous frame's by the
// ICP variant the tracker's name selects, seeded by the motion model.
#include <optional>

#include "rgbdslam/odometry/frame_to_frame.h"
#include "rgbdslam/registration/registration.h"

namespace rgbdslam {

/// One frame as the landmark trackers use it: the moving set registered onto the previous frame, and the
/// fixed set the next frame is registered onto (the same cloud unless landmarks.reference_count asks for a
/// denser one).
struct LandmarkFrame {
  RegistrationCloud moving;
  std::optional<RegistrationCloud> fixed;  ///< empty: `moving` is also the fixed set
  const RegistrationCloud& fixedSet() const { return fixed ? *fixed : moving; }
  /// The fixed set's search structure while this frame is the reference (a keyframe serves many frames).
  mutable RegistrationTargetCache fixed_search;
};

class FrameToFrameRegistrationTracker final : public FrameToFrameTracker<LandmarkFrame> {
 public:
  FrameToFrameRegistrationTracker(const TrackerConfig& config, const PinholeCamera& camera);
  bool usesColour() const override { return config_.registration.alpha > 0.0f; }
  std::unique_ptr<Tracker> clone() const override { return std::make_unique<FrameToFrameRegistrationTracker>(*this); }

 private:
  LandmarkFrame prepare(const RgbdFrame& frame) const override;
  AlignmentOutcome align(const LandmarkFrame& current, const LandmarkFrame& reference,
                         const Eigen::Isometry3d& T_ref_cur_init) const override;
};

/// Fills config.registration from a tracker name: icp-p2p-<nn>, icp-p2l-<nn>, icp-p2l-lm-<nn>,
/// icp-photogeo-<nn> (6-D photogeometric correspondences of Eq. 4, alpha 0.8, point-to-plane Eq. 7), gicp, nicp; <nn> is one of
/// bf, kdtree, rbc-exact, rbc-approx. Returns false when the name is not of this family.
bool configureRegistrationTracker(const std::string& name, RegistrationOptions& options);

/// The landmark-extraction and tracker defaults of the seed-000 trackers (icp-photogeo-*) that live outside
/// RegistrationOptions, applied where the configuration still holds the generic struct default (see
/// docs/registration_benchmark.md for why). No-op for other names. The tracker's constructor applies it.
void applyLandmarkTrackerDefaults(TrackerConfig& config);

}  // namespace rgbdslam
