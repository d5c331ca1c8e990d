#pragma once
// Sub-maps (seed 002 Sect. III-1): local reconstructions started "in a periodical manner, depending on the
// travelled distance and the difference in angle regarding the last local reconstruction". Each sub-map has its
// own frame (its first camera pose = the origin = a pose-graph node), the in-sub-map poses of its frames, its first
// and last frames (kept for the registrations of Sect. III-2 and III-4), and a map model.
//
// The model is an interface so that the voxel-hashing TSDF (module `mapping`) can replace the coloured point cloud
// used now (seed 000's global point-cloud model: a voxel grid keeping the mean point and colour per voxel).
#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/ply.h"

namespace rgbdslam {

/// The map of one sub-map, in the sub-map's own frame.
class SubmapModel {
 public:
  virtual ~SubmapModel() = default;
  virtual std::string name() const = 0;
  /// Fuses one frame (depth in metres, 0 = invalid; colour may be empty) seen from T_submap_cam.
  virtual void integrate(const RgbdFrame& frame, const Eigen::Isometry3d& T_submap_cam) = 0;
  /// Appends the model's points, mapped by T_world_submap, to `out` (colours too when the model has them).
  virtual void appendCloud(const Eigen::Isometry3d& T_world_submap, PointCloud& out) const = 0;
  /// Appends a mesh of the model mapped by T_world_submap; false when the model has no surface (a point cloud).
  virtual bool appendMesh(const Eigen::Isometry3d& /*T_world_submap*/, TriangleMesh& /*out*/) const { return false; }
  virtual std::size_t memoryBytes() const = 0;
  /// The back-end closed the sub-map: no more integrate() calls. A model may move its data out of RAM here
  /// (the TSDF model swaps its blocks to disk); appendCloud / appendMesh must still work afterwards.
  virtual void onClosed() {}
};

/// Which SubmapModel `rgbdslam run` gives the sub-maps (backend.submap_model).
enum class SubmapModelKind { Tsdf, PointCloud };
std::string toString(SubmapModelKind kind);
/// "tsdf" | "point-cloud"; throws Error naming the key otherwise.
SubmapModelKind parseSubmapModelKind(const std::string& name);

/// Builds a fresh, empty model for a new sub-map seen through `camera` (ideal pinhole).
using SubmapModelFactory = std::function<std::unique_ptr<SubmapModel>(const PinholeCamera& camera)>;

/// Mean point and colour per voxel of a hashed grid; insertion order is kept, so results are deterministic.
class VoxelGridCloud {
 public:
  /// Throws Error for a voxel size <= 0.
  explicit VoxelGridCloud(double voxel_size);
  void add(const Eigen::Vector3d& p, const Rgb8* colour);
  std::size_t size() const { return cells_.size(); }
  double voxelSize() const { return voxel_; }
  /// The mean of every voxel, mapped by T.
  void appendTo(const Eigen::Isometry3d& T, PointCloud& out, bool with_colour) const;
  std::size_t memoryBytes() const;

 private:
  struct Cell {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Vector3f colour_sum = Eigen::Vector3f::Zero();
    std::uint32_t count = 0, colour_count = 0;
  };
  double voxel_;
  std::unordered_map<std::uint64_t, std::uint32_t> index_;
  std::vector<Cell> cells_;
};

/// Voxel-downsamples a cloud (the mean of the points, colours and normals falling in each voxel).
PointCloud voxelDownsample(const PointCloud& cloud, double voxel_size);

struct PointCloudModelOptions {
  double voxel_size = 0.01;  ///< metres
  int stride = 4;            ///< use every n-th row and column of the depth image
  float min_depth = 0.1f, max_depth = 3.5f;  ///< metres; other depths are not fused
};
void validate(const PointCloudModelOptions& options);

/// The coloured point-cloud sub-map model (seed 000's global model, per sub-map).
class PointCloudSubmapModel final : public SubmapModel {
 public:
  PointCloudSubmapModel(const PinholeCamera& camera, const PointCloudModelOptions& options);
  std::string name() const override { return "point-cloud"; }
  void integrate(const RgbdFrame& frame, const Eigen::Isometry3d& T_submap_cam) override;
  void appendCloud(const Eigen::Isometry3d& T_world_submap, PointCloud& out) const override;
  std::size_t memoryBytes() const override { return grid_.memoryBytes(); }
  std::size_t size() const { return grid_.size(); }

 private:
  PinholeCamera camera_;
  PointCloudModelOptions options_;
  VoxelGridCloud grid_;
  bool has_colour_ = false;
};

SubmapModelFactory pointCloudModelFactory(const PointCloudModelOptions& options);

/// A frame kept by a sub-map (its first and last), with its pose in the sub-map.
struct KeyFrame {
  RgbdFrame frame;
  Eigen::Isometry3d T_submap_cam = Eigen::Isometry3d::Identity();
};

struct Submap {
  int id = 0;
  Eigen::Isometry3d T_world_submap_odometry = Eigen::Isometry3d::Identity();  ///< the origin from odometry
  KeyFrame first, last;
  std::vector<int> frame_indices;                 ///< of the frames in the sub-map, in order
  std::vector<double> timestamps;
  std::vector<Eigen::Isometry3d> T_submap_cam;    ///< in-sub-map pose of each frame
  double path_length = 0.0;    ///< metres travelled inside the sub-map (odometry)
  double path_rotation = 0.0;  ///< radians turned inside the sub-map
  bool lost_before = false;    ///< frames were rejected between the previous sub-map's last frame and the first
  /// Summed variances (m^2, rad^2) of the unconfirmed recoveries (TrackingResult::unconfirmed) since the previous
  /// sub-map's first frame, this one's first included: they widen the edge from the previous sub-map.
  double unconfirmed_variance_translation = 0.0;
  double unconfirmed_variance_rotation = 0.0;
  /// The frames from this index on (its last unconfirmed recovery after the first frame) are tied by continuous
  /// odometry to the next sub-map's first frame, not to this one's: their optimised poses follow the next node,
  /// unless that first frame is an unconfirmed recovery itself (first_unconfirmed).
  std::size_t follows_next_from = std::numeric_limits<std::size_t>::max();
  bool first_unconfirmed = false;  ///< the first frame is an unconfirmed recovery
  std::unique_ptr<SubmapModel> model;
  double closed_at_ms = 0.0;   ///< back-end clock when the front-end closed it (latency)
};

/// Seed 002 Sect. III-1 / IV: a new sub-map starts when the camera has moved more than max_translation or turned
/// more than max_rotation since the current sub-map began (0.3 m and 90 deg in the paper).
bool submapLimitReached(const Eigen::Isometry3d& T_submap_cam, double max_translation, double max_rotation_rad);

}  // namespace rgbdslam
