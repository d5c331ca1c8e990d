#pragma once
// The TSDF sub-map model (seed 002 Sect. III-1): each sub-map is a local reconstruction in its own frame ("the
// current pose in the InfiniTAM algorithm is reset so that each sub-cloud starts in the origin of the local
// coordinate frame"), fixed once closed; only its pose (a pose-graph node) is optimised. Here the local
// reconstruction is a voxel-hashing TsdfVolume (module `mapping`) with the tracker's mapping options.
//
// Bounded memory: when the back-end closes a sub-map (onClosed) its blocks go to the volume's swap file and the
// block pool is freed, so a long run holds only the open sub-map's voxels in RAM; meshing at the end reads the
// closed sub-maps' blocks back from disk (TsdfVolume::extractMesh sees every tier).
#include <memory>
#include <mutex>
#include <optional>

#include "rgbdslam/backend/submap.h"
#include "rgbdslam/mapping/tsdf_volume.h"

namespace rgbdslam {

struct TsdfSubmapOptions {
  TsdfOptions volume;             ///< voxel size, truncation, weights, colour, depth range, swap folder
  bool swap_out_on_close = true;  ///< onClosed() moves every block to disk (false: they stay in RAM)
};

class TsdfSubmapModel final : public SubmapModel {
 public:
  /// camera: the (ideal pinhole) camera of the frames. Throws Error for invalid volume options.
  TsdfSubmapModel(const PinholeCamera& camera, const TsdfSubmapOptions& options);
  std::string name() const override { return "tsdf"; }
  /// Throws Error when the depth image does not match the camera; colour of another size is ignored.
  void integrate(const RgbdFrame& frame, const Eigen::Isometry3d& T_submap_cam) override;
  /// The mesh's vertices (with colours and area-weighted normals), mapped by T_world_submap. Colours and normals
  /// are appended only when `out` already has one per point (or is empty), so that `out` stays consistent.
  void appendCloud(const Eigen::Isometry3d& T_world_submap, PointCloud& out) const override;
  /// Marching cubes over every tier, mapped by T_world_submap; true (a TSDF always has a surface, maybe empty).
  /// The back-end asks a closed sub-map for its cloud and then its mesh: the local mesh appendCloud extracted is
  /// kept for the next appendMesh (one marching cubes per sub-map, not two), then dropped.
  bool appendMesh(const Eigen::Isometry3d& T_world_submap, TriangleMesh& out) const override;
  /// RAM held by the volume (blocks in the pool plus hash tables).
  std::size_t memoryBytes() const override;
  void onClosed() override;

  const TsdfVolume& volume() const { return *volume_; }
  /// The volume's frame in the sub-map frame (identity unless set): where its voxel grid lies. A sub-map fused
  /// together with the tracker's world volume (TsdfVolume::integrate's twin) is laid on the world grid,
  /// T_submap_volume = T_world_submap^-1 at its start. Throws Error once the volume has content.
  void setVolumePose(const Eigen::Isometry3d& T_submap_volume);
  const Eigen::Isometry3d& volumePose() const { return T_submap_volume_; }
  /// The volume of the open sub-map, for a tracker that fuses into it and ray-casts it (SlamBackend::openSubmapFor).
  /// Throws Error once the sub-map is closed.
  TsdfVolume& openVolume();
  bool closed() const { return closed_; }

 private:
  PinholeCamera camera_;
  TsdfSubmapOptions options_;
  std::unique_ptr<TsdfVolume> volume_;
  Eigen::Isometry3d T_submap_volume_ = Eigen::Isometry3d::Identity();
  bool closed_ = false;
  mutable std::mutex cache_mutex_;
  mutable std::optional<TriangleMesh> cached_mesh_;  ///< of a closed sub-map, from appendCloud to appendMesh
};

SubmapModelFactory tsdfModelFactory(const TsdfSubmapOptions& options);

/// Fuses a sub-map's volume, placed at T_world_sub, into `global` (same voxel size and truncation): every voxel of
/// `global` within the mapped sub-map takes the sub-map's trilinear TSDF and colour there (all 8 corners observed;
/// the weight is their smallest) and is averaged with what `global` already holds, weighted by the observation
/// weights (the running average of KinectFusion Eq. 11-13, capped at max_weight). Overlapping sub-maps thus become
/// one surface, not layers (issue 17). Returns the number of global voxels updated. Throws Error when the voxel
/// sizes or truncations differ.
std::size_t fuseVolumeInto(const TsdfVolume& sub, const Eigen::Isometry3d& T_world_sub, TsdfVolume& global);

}  // namespace rgbdslam
