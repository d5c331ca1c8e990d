#pragma once
// Private storage of TsdfVolume: the block pool shared by the active and host tiers, and the swap file.
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "rgbdslam/mapping/tsdf_volume.h"

namespace rgbdslam {

/// Voxel blocks in chunks (addresses stay valid as the pool grows), with a free list and per-slot metadata.
struct TsdfVolume::Pool {
  static constexpr int kChunk = 64;  // 256 KiB of blocks per allocation
  std::vector<std::unique_ptr<VoxelBlock[]>> chunks;
  std::vector<BlockCoord> coord;      ///< per slot
  std::vector<int> last_seen;         ///< frame that last touched the slot
  std::vector<std::uint8_t> tier;     ///< kFree, kActive or kHost
  static constexpr std::uint8_t kFree = 0, kActive = 1, kHost = 2;
  std::vector<std::int32_t> free_slots;
  std::size_t used = 0;

  std::size_t capacity() const { return chunks.size() * kChunk; }
  VoxelBlock& block(std::int32_t slot) { return chunks[slot / kChunk][slot % kChunk]; }
  const VoxelBlock& block(std::int32_t slot) const { return chunks[slot / kChunk][slot % kChunk]; }
  std::int32_t acquire() {
    if (free_slots.empty()) {
      const std::int32_t first = std::int32_t(capacity());
      chunks.emplace_back(new VoxelBlock[kChunk]);
      coord.resize(capacity(), BlockCoord::Zero());
      last_seen.resize(capacity(), 0);
      tier.resize(capacity(), kFree);
      for (int i = kChunk - 1; i >= 0; --i) free_slots.push_back(first + i);
    }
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
};

/// Fixed-size block records in an unlinked temporary file (it vanishes with the process).
struct TsdfVolume::SwapFile {
  int fd = -1;
  std::string path;
  std::int64_t records = 0;
  std::vector<std::int32_t> free_records;

  explicit SwapFile(const std::string& dir);
  ~SwapFile();
  std::int32_t write(const VoxelBlock& block);
  void read(std::int32_t record, VoxelBlock& block) const;
  void release(std::int32_t record) { free_records.push_back(record); }
};

/// floor(a / b) for b > 0.
inline int floorDiv(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

}  // namespace rgbdslam
