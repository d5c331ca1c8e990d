#pragma once
// A truncated signed distance volume on hashed voxel blocks (KinectFusion, Newcombe et al. 2011, Sect. 3.3
// "Mapping as surface reconstruction"; InfiniTAM's voxel-block hashing and swapping, seed 002 Sect. II:
// tracking, allocation, integration, swapping, raycasting). One instance per (sub-)map, in its own local
// frame "volume": poses passed in are T_volume_cam.
//
// Memory tiers (InfiniTAM's device/host swapping, on a CPU): blocks the camera has not touched for
// `inactive_frames` integrations leave the active hash table (so allocation, integration and raycasting only
// see the active region) and wait in RAM; when the RAM used by blocks exceeds `memory_budget_mb`, the least
// recently seen ones go to a swap file. Any block comes back to the active table when a frame touches it.
// Meshing and readBlock() see all tiers.
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/image.h"
#include "rgbdslam/io/ply.h"
#include "rgbdslam/mapping/block_hash.h"
#include "rgbdslam/preprocess/frame_pyramid.h"

namespace rgbdslam {

class HashBlockLookup;
class DenseBlockLookup;

struct TsdfOptions {
  float voxel_size = 0.01f;       ///< metres
  float truncation = 0.04f;       ///< mu (m): signed distances are clamped to [-mu, mu] and stored / mu
  int max_weight = 100;           ///< cap of the running-average weight (1..255); lower adapts faster
  float min_depth = 0.1f;         ///< depths outside [min_depth, max_depth] are not integrated
  float max_depth = 4.0f;
  int allocation_stride = 2;      ///< cast allocation rays through every n-th pixel (blocks span many pixels)
  bool integrate_colour = true;   ///< keep a running average of colour per voxel
  int inactive_frames = 30;       ///< blocks untouched for this many integrations leave the active table
  double memory_budget_mb = 0;    ///< RAM for voxel blocks and their tables; beyond it blocks go to disk (0 = no limit)
  /// Over the budget, also active blocks the current frame has not touched go to disk (after the host tier).
  /// false: only blocks that left the active table go, so a budget never changes what integration and ray
  /// casting see (the pipeline's default); the active region (inactive_frames) may then exceed the budget.
  bool spill_active = true;
  std::string swap_dir;           ///< folder of the swap file ("" = the system temporary folder)
};

/// 8 bytes: normalised TSDF in [-1, 1], observation weight, colour.
struct Voxel {
  float tsdf = 1.0f;
  std::uint8_t weight = 0;
  Rgb8 colour;
};
static_assert(sizeof(Voxel) == 8);

inline constexpr int kBlockSide = 8;
inline constexpr int kBlockVoxels = kBlockSide * kBlockSide * kBlockSide;

struct VoxelBlock {
  std::array<Voxel, kBlockVoxels> voxels;
  static int index(int x, int y, int z) { return (z * kBlockSide + y) * kBlockSide + x; }
};

enum class BlockTier { None, Active, Host, Disk };

struct RaycastOptions {
  bool colour = false;            ///< fill RaycastResult::colour
  bool normals = true;            ///< fill RaycastResult::normals (from neighbouring vertices, as InfiniTAM)
  float max_normal_jump = 0.05f;  ///< relative depth step treated as an edge for the normals
  float min_depth = 0.1f;         ///< ray start / end (m)
  float max_depth = 5.0f;
  int range_tile = 8;             ///< pixels per tile of the min/max depth range image (0 = no range image)
  /// Optional depth (m, 0 = invalid, any resolution: sampled at the same relative position) of the frame just
  /// fused at this pose. A ray starts `hint_margin` truncation distances before the nearest valid hint depth in
  /// its footprint (or, in a hole, in its range tile) instead of at the range image's near end, skipping the
  /// free space that the frame itself has shown empty. A surface the model holds further in front than that
  /// (not seen by this frame) is not predicted, and rays whose whole range tile has no valid hint are not cast:
  /// the frame saw nothing there, and those rays were the longest marches (half of all steps on fr1/rpy).
  const DepthImage* depth_hint = nullptr;
  /// In units of the truncation distance mu. The fused band starts mu before the hint, so 1 mu reaches it;
  /// 2 mu cost one more stride per ray for no change in ATE (docs/mapping.md).
  float hint_margin = 1.0f;
  /// Block lookups through a dense grid over the active blocks' bounding box (false: through the hash table,
  /// the reference twin; both give the same result bit for bit).
  bool dense_block_lookup = true;
};

struct RaycastResult {
  DepthImage depth;      ///< z of the first zero crossing, 0 where the ray hits nothing
  VertexMap vertices;    ///< camera frame
  NormalMap normals;     ///< camera frame, facing the camera
  ColourImage colour;
};

struct TsdfStats {
  std::size_t active_blocks = 0, host_blocks = 0, disk_blocks = 0;
  std::size_t ram_bytes = 0;       ///< blocks in RAM (all slots of the pool) plus hash tables
  std::size_t peak_ram_bytes = 0;
  std::size_t blocks_written_to_disk = 0, blocks_read_from_disk = 0;
  std::size_t last_frame_blocks = 0;  ///< blocks the last integrate() updated
};

class TsdfVolume {
 public:
  explicit TsdfVolume(const TsdfOptions& options = {});
  ~TsdfVolume();
  TsdfVolume(const TsdfVolume&) = delete;
  TsdfVolume& operator=(const TsdfVolume&) = delete;

  const TsdfOptions& options() const { return options_; }
  float blockSize() const { return options_.voxel_size * kBlockSide; }

  /// Fuses one depth frame (metres, 0 = invalid; ideal pinhole `camera`) and its registered colour (may be
  /// empty) seen from T_volume_cam: allocates the blocks along each ray's truncation band, then updates
  /// only the blocks this frame touched (KinectFusion Eq. 11-13 running average).
  ///
  /// `twin` (optional): a second volume on the same grid -- same frame, sameGrid() options -- that takes the same
  /// frame in the same pass, the projection and image lookups shared: it ends bit-identical to twin->integrate()
  /// with the same arguments (its own prior content, tables, swapping and budget). The pipeline fuses each frame
  /// into the tracker's world volume and the back-end's open sub-map this way (one projection per frame).
  /// Throws Error when the twin's grid options differ.
  void integrate(const DepthImage& depth, const ColourImage& colour, const PinholeCamera& camera,
                 const Eigen::Isometry3d& T_volume_cam, TsdfVolume* twin = nullptr);
  /// Whether a volume with `other` options integrates on the same grid (voxel size, truncation, weight cap, depth
  /// range, allocation stride, colour): the condition for a twin.
  bool sameGrid(const TsdfOptions& other) const;

  /// Ray-casts the zero crossing seen from T_volume_cam (KinectFusion Sect. 3.4 "Surface prediction"), over
  /// the active blocks.
  RaycastResult raycast(const PinholeCamera& camera, const Eigen::Isometry3d& T_volume_cam,
                        const RaycastOptions& options) const;
  /// raycast() into caller-owned images (reused between calls: no per-frame allocation).
  void raycastInto(const PinholeCamera& camera, const Eigen::Isometry3d& T_volume_cam, const RaycastOptions& options,
                   RaycastResult& out) const;

  /// Marching cubes over every block in every tier, vertices in the volume frame with colours.
  TriangleMesh extractMesh() const;
  /// Marching cubes written to a PLY file (writePly's format) block by block as it goes: z-slabs of blocks, a
  /// vertex kept in memory only while the next slab can still share it, triangles in a side file until the
  /// vertices are done. The same vertices and triangles as extractMesh() in another order, without the whole
  /// mesh in memory. Returns {vertices, triangles}; throws Error naming the file when it cannot be written.
  std::pair<std::size_t, std::size_t> writeMeshPly(const std::string& path) const;
  /// The mesh's vertices with colours and area-weighted normals.
  PointCloud extractPointCloud() const;
  /// The same cloud reduced to the mean of each cell of edge cell_size (what voxelDownsample gives, up to the
  /// order of points and of the sums), extracted in writeMeshPly's slabs: the whole mesh and the full cloud are
  /// never in memory, only the vertices and cells the next slab can still reach. Throws Error for a cell <= 0.
  PointCloud extractMeshCloud(double cell_size) const;

  /// The block at `coord`, allocated (fresh voxels) or swapped in if needed, in the active tier.
  VoxelBlock& activateBlock(const BlockCoord& coord);
  /// A copy of the block from whichever tier holds it.
  std::optional<VoxelBlock> readBlock(const BlockCoord& coord) const;
  /// The block at `coord` where it lies in RAM (the active or host tier), not copied; nullptr when it is in the
  /// swap file or not allocated. Valid until the volume next changes.
  const VoxelBlock* findBlockInRam(const BlockCoord& coord) const;
  /// Every block in the swap file, seen in place (the file mapped read-only) or, where it cannot be mapped, as
  /// copies. Valid while it lives and the volume does not change.
  class SwappedBlocks {
   public:
    SwappedBlocks() = default;
    SwappedBlocks(SwappedBlocks&& other) noexcept;
    SwappedBlocks& operator=(SwappedBlocks&&) = delete;
    ~SwappedBlocks();
    std::vector<std::pair<BlockCoord, const VoxelBlock*>> blocks;

   private:
    friend class TsdfVolume;
    void* map_ = nullptr;
    std::size_t map_bytes_ = 0;
    std::vector<VoxelBlock> copies_;
  };
  SwappedBlocks swappedBlocks() const;
  BlockTier tierOf(const BlockCoord& coord) const;
  /// Every block coordinate in every tier.
  std::vector<BlockCoord> blockCoords() const;
  /// Moves every active block to `tier` (Host or Disk) now, regardless of the policy (tests, sub-map hand-off).
  void swapOutAll(BlockTier tier);

  /// Trilinear TSDF (metres, not normalised) at a point of the volume frame, over active blocks; empty where a
  /// corner is unallocated or unobserved.
  /// With `gradient`, also the trilinear field's gradient there (dimensionless: metres of distance per metre).
  std::optional<float> signedDistance(const Eigen::Vector3f& p_volume, Eigen::Vector3f* gradient = nullptr) const;

  TsdfStats stats() const;
  int integratedFrames() const { return frame_; }

 private:
  friend class HashBlockLookup;  // the ray caster's block lookups (voxel_reader.h)
  friend class DenseBlockLookup;
  struct Pool;
  struct SwapFile;
  std::int32_t acquireSlot();
  void makeRoom();
  void moveToHost(const BlockCoord& coord, std::int32_t slot);
  /// Writes the blocks of `slots` (active or host) to the swap file in one batch and frees their slots.
  void moveToDisk(const std::vector<std::int32_t>& slots);
  /// The slot of the block at `coord`, made active: from the host tier or the swap file, else a new block (its
  /// voxels initialised, or with `defer_init` marked for the integration pass to initialise).
  std::int32_t activate(const BlockCoord& coord, bool defer_init = false);
  /// Marks an active slot as touched by the current frame (once) and lists it in frame_blocks_.
  void touch(std::int32_t slot);
  /// The block at `coord` (allocated or swapped in if it is not active), touched.
  std::int32_t activateTouched(const BlockCoord& coord);
  void retireInactive();
  std::size_t ramBytes() const;
  const VoxelBlock* findBlockAnyTier(const BlockCoord& coord, VoxelBlock& scratch) const;

  TsdfOptions options_;
  std::unique_ptr<Pool> pool_;
  std::unique_ptr<SwapFile> swap_;
  BlockHashTable active_, host_, disk_;
  std::vector<std::int32_t> frame_blocks_;        ///< slots touched by the current frame
  std::vector<std::int32_t> twin_slots_;          ///< the twin's slot of each frame_blocks_ entry (integrate)
  struct RayBlock {
    BlockCoord coord;
    std::int32_t slot;  ///< in the active table when looked up, or kNotFound
  };
  std::vector<std::vector<RayBlock>> ray_blocks_;  ///< per-row scratch of the allocation pass
  std::size_t budget_blocks_ = 0;                  ///< 0 = unlimited
  std::size_t peak_ram_bytes_ = 0;
  std::size_t written_to_disk_ = 0, read_from_disk_ = 0;
  int frame_ = 0;
  /// The integration whose makeRoom() ran out of blocks to spill; until the next one (or a block retires to the
  /// host tier) another scan of the pool would find nothing either (acquireSlot).
  int spill_exhausted_frame_ = -1;
};

/// Shades a raycast for viewing: albedo (the colour map, or grey) x (ambient + diffuse from a light at the
/// camera), black where nothing was hit.
ColourImage shadeRaycast(const RaycastResult& raycast);

}  // namespace rgbdslam
