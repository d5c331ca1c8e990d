#pragma once
// Private storage of TsdfVolume: the block pool shared by the active and host tiers, and the swap file.
#include <cstdint>
#include <cstdlib>
#include <new>
#include <type_traits>
#include <memory>
#include <string>
#include <vector>

#include "rgbdslam/mapping/tsdf_volume.h"
#include "rgbdslam/mapping/voxel_memory.h"

namespace rgbdslam {

/// Voxel blocks in chunks of 64 (addresses stay valid as the pool grows), with a free list and per-slot metadata.
/// The chunks are cut from 2 MiB regions (rgbdslam/mapping/voxel_memory.h: one huge page each, reused across
/// volumes); a region's chunks join the pool as it grows, all at once or one by one.
struct TsdfVolume::Pool {
  static constexpr int kChunk = 64;  // 256 KiB of blocks
  static constexpr int kRegionChunks = int(kVoxelRegionBytes / (kChunk * sizeof(VoxelBlock)));
  static_assert(std::size_t(kRegionChunks) * kChunk * sizeof(VoxelBlock) == kVoxelRegionBytes);
  /// Regions go back to the process's cache, not to the system directly (and were never taken from malloc:
  /// freeing a multi-MiB malloc chunk raises glibc's dynamic mmap threshold, after which the frame loop's image
  /// buffers stay in the heap and the process keeps ~60 MB more resident on a long run).
  struct GiveBack {
    void operator()(VoxelBlock* p) const { detail::giveVoxelRegion(p); }
  };
  std::vector<std::unique_ptr<VoxelBlock, GiveBack>> regions;  ///< owns the chunks' memory
  std::vector<VoxelBlock*> chunks;        ///< kChunk blocks each
  std::vector<VoxelBlock*> spare_chunks;  ///< of the last region, not in the pool yet (lowest address last)
  std::vector<BlockCoord> coord;          ///< per slot
  std::vector<int> last_seen;             ///< frame that last touched the slot
  std::vector<std::uint8_t> tier;         ///< kFree, kActive or kHost
  /// Per slot: its voxels are not initialised yet; set by an allocation of the integration pass, which then
  /// initialises the block in parallel, right before updating it (TsdfVolume::integrate).
  std::vector<std::uint8_t> uninitialised;
  static constexpr std::uint8_t kFree = 0, kActive = 1, kHost = 2;
  std::vector<std::int32_t> free_slots;
  std::size_t used = 0;

  std::size_t capacity() const { return chunks.size() * kChunk; }
  VoxelBlock& block(std::int32_t slot) { return chunks[slot / kChunk][slot % kChunk]; }
  const VoxelBlock& block(std::int32_t slot) const { return chunks[slot / kChunk][slot % kChunk]; }
  /// A free slot; when none is left the pool grows by the rest of its current region when `whole_region` (the
  /// memory budget has room for it), else by one chunk, taking a new region when the current one is used up.
  std::int32_t acquire(bool whole_region = true) {
    if (free_slots.empty()) grow(whole_region);
    const std::int32_t slot = free_slots.back();
    free_slots.pop_back();
    ++used;
    return slot;
  }
  void release(std::int32_t slot) {
    tier[slot] = kFree;
    free_slots.push_back(slot);
    --used;
  }

 private:
  void grow(bool whole_region) {
    if (spare_chunks.empty()) {
      std::unique_ptr<VoxelBlock, GiveBack> region(static_cast<VoxelBlock*>(detail::takeVoxelRegion()));
      VoxelBlock* blocks = region.get();
      regions.push_back(std::move(region));  // given back, not lost, if this throws
      for (int c = kRegionChunks - 1; c >= 0; --c) spare_chunks.push_back(blocks + std::size_t(c) * kChunk);
    }
    const int n = whole_region ? int(spare_chunks.size()) : 1;
    const std::int32_t first = std::int32_t(capacity());
    for (int c = 0; c < n; ++c) {
      VoxelBlock* chunk = spare_chunks.back();
      spare_chunks.pop_back();
      chunks.push_back(chunk);  // not initialised: each block is, when it is first activated (TsdfVolume::activate)
    }
    coord.resize(capacity(), BlockCoord::Zero());
    last_seen.resize(capacity(), 0);
    tier.resize(capacity(), kFree);
    uninitialised.resize(capacity(), 0);
    for (std::int32_t i = std::int32_t(capacity()) - 1; i >= first; --i) free_slots.push_back(i);
  }
};
static_assert(std::is_trivially_destructible_v<VoxelBlock>, "the pool frees its regions without destructors");

/// Fixed-size block records in an unlinked temporary file (it vanishes with the process).
struct TsdfVolume::SwapFile {
  int fd = -1;
  std::string path;
  std::int64_t records = 0;
  std::vector<std::int32_t> free_records;

  explicit SwapFile(const std::string& dir);
  ~SwapFile();
  /// Writes the blocks to new records (free ones first, then appended), runs of consecutive records with one
  /// pwritev each; the records in the blocks' order.
  std::vector<std::int32_t> write(const std::vector<const VoxelBlock*>& blocks);
  void read(std::int32_t record, VoxelBlock& block) const;
  void release(std::int32_t record) { free_records.push_back(record); }
};

/// floor(a / b) for b > 0.
inline int floorDiv(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

}  // namespace rgbdslam
