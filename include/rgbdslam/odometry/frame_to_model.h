#pragma once
// KinectFusion's frame-to-model tracking (Newcombe et al. 2011, Sect. 3.5; seed 003 Sect. II-B "multi-scale
// frame-to-model ICP"): each frame is aligned by coarse-to-fine projective point-to-plane ICP against the
// surface ray-cast from the TSDF at the last pose, then fused into the TSDF, then the model is ray-cast at
// the new pose for the next frame. The motion model seeds the ICP; a failed frame keeps the prediction and is
// not integrated (a bad pose would corrupt the map).
#include <memory>

#include "rgbdslam/mapping/tsdf_volume.h"
#include "rgbdslam/odometry/tracker.h"

namespace rgbdslam {

class FrameToModelTracker final : public Tracker {
 public:
  FrameToModelTracker(const TrackerConfig& config, const PinholeCamera& camera);
  std::string name() const override { return config_.name; }
  bool usesColour() const override { return config_.mapping.volume.integrate_colour || photometric(); }
  /// Aligns the frame against the model from the motion prior; fuses nothing.
  TrackingResult track(const RgbdFrame& frame) override;
  bool estimatesOnly() const override { return true; }
  /// Aligns the frame last passed to track() against the model from T_world_init (recovery's candidates).
  std::optional<TrackingResult> trackFrom(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_init) override;
  /// Tracked / Recovered: fuse the frame at T_world_cam and ray-cast the model there; Rejected: motion prior only.
  StageTimes commit(const std::shared_ptr<const RgbdFrame>& frame, const Eigen::Isometry3d& T_world_cam,
                    CommitKind kind) override;
  /// Restarts the motion prior at T_world_cam; fuses nothing.
  bool relocalise(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) override;

  /// The map, in the frame of the first camera (the world frame).
  const TsdfVolume& volume() const { return *volume_; }
  /// The last model prediction (tracking resolution) and the pose it was cast from.
  const RaycastResult& modelRaycast() const { return model_; }
  /// The model prediction as the tracker aligns against it (raycast at modelCamera(), then halvings).
  const FramePyramid& modelPyramid() const { return model_pyramid_; }
  const PinholeCamera& modelCamera() const { return model_camera_; }
  /// The ICP options as this tracker runs them (tracker.icp with the mapping overrides applied).
  const ProjectiveIcpOptions& icpOptions() const { return config_.icp; }
  /// Pose of the last model prediction.
  const Eigen::Isometry3d& modelPose() const { return T_world_model_; }

 private:
  void predictModel(const Eigen::Isometry3d& T_world_cam, const DepthImage& fused_depth);
  void align(const Eigen::Isometry3d& T_world_init, TrackingResult& result) const;
  bool photometric() const { return config_.icp.photometric_weight > 0.0f; }

  TrackerConfig config_;
  PinholeCamera camera_;        ///< of the input frames (ideal pinhole)
  PinholeCamera model_camera_;  ///< of the ray-cast model (camera_ scaled by raycast_scale)
  std::unique_ptr<TsdfVolume> volume_;
  MotionModel motion_;
  RaycastResult model_;
  FramePyramid model_pyramid_;
  Eigen::Isometry3d T_world_model_ = Eigen::Isometry3d::Identity();
  bool has_model_ = false;
  FramePyramid pending_;       ///< the frame last passed to track(), preprocessed
  double pending_stamp_ = -1;
};

}  // namespace rgbdslam
