#pragma once
// KinectFusion's frame-to-model tracking (Newcombe et al. 2011, Sect. 3.5; seed 003 Sect. II-B "multi-scale
// frame-to-model ICP"): each frame is aligned by coarse-to-fine projective point-to-plane ICP against the
// surface ray-cast from the TSDF at the last pose, then fused into the TSDF, then the model is ray-cast at
// the new pose for the next frame. The motion model seeds the ICP; a failed frame keeps the prediction and is
// not integrated (a bad pose would corrupt the map).
#include <deque>
#include <memory>
#include <utility>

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

  /// Issue 12.2, one fusion per frame (seed 002 Sect. III-1: each sub-map is the tracker's scene): the model is
  /// `volume`, placed in the world at T_world_volume (the back-end's open sub-map); commit() fuses into it and
  /// ray-casts it, and the tracker's own volume stays empty. When `volume` is not the one of the last call (a
  /// sub-map starts), the last seedFrames() committed frames are fused into it first, so that tracking does not go
  /// blind at the hand-over. Call before every commit(); nullptr goes back to the tracker's own world volume.
  void setModelVolume(TsdfVolume* volume, const Eigen::Isometry3d& T_world_volume);
  /// Issue 17 (the back-end's cost): the next commit() also fuses the frame into `twin`, a volume on the grid of
  /// the model volume (in the world frame, TsdfVolume::sameGrid options), in the same pass
  /// (TsdfVolume::integrate's twin): the back-end's open sub-map, laid on the world grid, gets each frame for a
  /// fraction of a second integration. nullptr: no twin. commit() throws Error for the model itself or a volume
  /// on another grid (TsdfVolume::integrate checks the twin).
  void setTwinVolume(TsdfVolume* twin) { twin_ = twin; }
  /// Replaces the tracker's own world volume by an empty one and drops the last model prediction, returning their
  /// memory (issue 13: the run writes this map and lets it go before the back-end builds its own). The next frame
  /// would be tracked against an empty model: call it when the frame loop is over.
  void releaseOwnVolume();
  /// How many recent committed frames seed a new model volume (they are kept, shared, until then).
  void setSeedFrames(int n);
  /// Frames fused into model volumes as seeds so far (counted once per seed fusion).
  std::size_t seededFrames() const { return seeded_frames_; }

  /// The map the tracker ray-casts: its own volume in the frame of the first camera (the world frame), or the
  /// volume given to setModelVolume.
  const TsdfVolume& volume() const { return *active_; }
  /// The pose of volume() in the world (identity for the tracker's own volume).
  const Eigen::Isometry3d& volumePose() const { return T_world_active_; }
  /// The model prediction as the tracker aligns against it (raycast at modelCamera(), then halvings).
  const FramePyramid& modelPyramid() const { return model_pyramid_; }
  const PinholeCamera& modelCamera() const { return model_camera_; }
  /// The ICP options as this tracker runs them (tracker.icp with the mapping overrides applied).
  const ProjectiveIcpOptions& icpOptions() const { return config_.icp; }
  /// Pose of the last model prediction.
  const Eigen::Isometry3d& modelPose() const { return T_world_model_; }
  /// Model predictions trackFrom has made at far candidates so far (mapping.recast_*).
  std::size_t recasts() const { return recasts_; }

 private:
  void predictModel(const Eigen::Isometry3d& T_world_cam, const DepthImage& fused_depth);
  /// The model ray-cast at T_world_cam (starting at depth_hint when given) and its halvings, into `pyramid`;
  /// `cast` holds the cast's buffers between calls.
  void predictInto(const Eigen::Isometry3d& T_world_cam, const DepthImage* depth_hint, RaycastResult& cast,
                   FramePyramid& pyramid) const;
  void align(const Eigen::Isometry3d& T_world_init, TrackingResult& result) const;
  /// Whether b is beyond mapping.recast_rotation_deg / recast_translation from a.
  bool farFrom(const Eigen::Isometry3d& T_world_a, const Eigen::Isometry3d& T_world_b) const;
  void alignAgainst(const FramePyramid& model, const Eigen::Isometry3d& T_world_model,
                    const Eigen::Isometry3d& T_world_init, TrackingResult& result) const;
  bool photometric() const { return config_.icp.photometric_weight > 0.0f; }

  TrackerConfig config_;
  PinholeCamera camera_;        ///< of the input frames (ideal pinhole)
  PinholeCamera model_camera_;  ///< of the ray-cast model (camera_ scaled by raycast_scale)
  std::unique_ptr<TsdfVolume> volume_;  ///< the tracker's own world volume
  TsdfVolume* active_ = nullptr;         ///< the volume fused and ray-cast: volume_ or setModelVolume's
  Eigen::Isometry3d T_world_active_ = Eigen::Isometry3d::Identity();
  TsdfVolume* twin_ = nullptr;  ///< setTwinVolume's
  int seed_frames_ = 0;
  std::deque<std::pair<std::shared_ptr<const RgbdFrame>, Eigen::Isometry3d>> recent_;  ///< committed, T_world_cam
  std::size_t seeded_frames_ = 0;
  MotionModel motion_;
  RaycastResult model_;  ///< the cast's buffers: its colour, and the previous level 0 to overwrite (see predictModel)
  FramePyramid model_pyramid_;
  Eigen::Isometry3d T_world_model_ = Eigen::Isometry3d::Identity();
  bool has_model_ = false;
  RaycastResult recast_;         ///< trackFrom's prediction at a far candidate: the cast's buffers
  FramePyramid recast_pyramid_;  ///< ... and the prediction (buffers reused between calls)
  Eigen::Isometry3d T_world_recast_ = Eigen::Isometry3d::Identity();  ///< ... made at this pose
  double recast_stamp_ = -1;     ///< ... for the frame of this timestamp (-1: none; the model has changed since)
  std::size_t recasts_ = 0;
  FramePyramid pending_;       ///< the frame last passed to track(), preprocessed
  GreyImage frame_grey_;       ///< that frame's luma before its 3x3 mean (a per-frame buffer)
  std::vector<int> source_strides_;  ///< per level, the ICP's (pending_ has vertices and normals there only)
  double pending_stamp_ = -1;
};

}  // namespace rgbdslam
