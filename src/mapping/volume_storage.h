#pragma once
// Private storage of TsdfVolume: the block pool shared by the active and host tiers, and the swap file.
#include <sys/mman.h>

#include <cstdint>
#include <cstdlib>
#include <new>
#include <type_traits>
#include <memory>
#include <string>
#include <vector>

#include "rgbdslam/mapping/tsdf_volume.h"

namespace rgbdslam {

/// Voxel blocks in chunks of 64 (addresses stay valid as the pool grows), with a free list and per-slot metadata.
/// A large pool grows by 2 MiB regions aligned to 2 MiB and marked for transparent huge pages: a block is 4 KiB,
/// a page of its own otherwise, and the ray caster's march hops between thousands of blocks per frame, so with
/// 4 KiB pages most block changes cost a TLB miss (a page walk, nested under a hypervisor).
struct TsdfVolume::Pool {
  static constexpr int kChunk = 64;  // 256 KiB of blocks
  static constexpr int kRegionChunks = 8;  // 2 MiB: one huge page
  /// Chunks are mapped from the system directly, not taken from malloc: freeing a multi-MiB malloc chunk raises
  /// glibc's dynamic mmap threshold, after which the frame loop's image buffers stay in the heap and the process
  /// keeps ~60 MB more resident on a long run.
  struct Unmap {
    std::size_t bytes = 0;
    void operator()(VoxelBlock* p) const { ::munmap(p, bytes); }
  };
  std::vector<std::unique_ptr<VoxelBlock, Unmap>> regions;  ///< owns the chunks' memory
  std::vector<VoxelBlock*> chunks;    ///< kChunk blocks each
  std::vector<BlockCoord> coord;      ///< per slot
  std::vector<int> last_seen;         ///< frame that last touched the slot
  std::vector<std::uint8_t> tier;     ///< kFree, kActive or kHost
  static constexpr std::uint8_t kFree = 0, kActive = 1, kHost = 2;
  std::vector<std::int32_t> free_slots;
  std::size_t used = 0;

  std::size_t capacity() const { return chunks.size() * kChunk; }
  VoxelBlock& block(std::int32_t slot) { return chunks[slot / kChunk][slot % kChunk]; }
  const VoxelBlock& block(std::int32_t slot) const { return chunks[slot / kChunk][slot % kChunk]; }
  /// A free slot; when none is left the pool grows by a huge-page region of kRegionChunks when `region_allowed`
  /// (the memory budget has room for it), else by one chunk. Each new 4 KiB page costs a fault of ~9 us on the
  /// project's virtual machines (16 MiB of chunks: 36 ms) against ~0.1 ms per 2 MiB huge page (16 MiB: 1.1-1.6
  /// ms), so a region is taken from the start: a volume of a few blocks holds 2 MiB, but the frame that starts a
  /// sub-map no longer pays 8 chunks of page faults (~5 ms).
  std::int32_t acquire(bool region_allowed = true) {
    if (free_slots.empty()) grow(region_allowed ? kRegionChunks : 1);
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
  void grow(int n_chunks) {
    const std::size_t bytes = std::size_t(n_chunks) * kChunk * sizeof(VoxelBlock);
    // A region is cut, 2 MiB-aligned, out of a mapping twice its size (the rest is unmapped again).
    const bool region = n_chunks == kRegionChunks;
    const std::size_t mapped = region ? 2 * bytes : bytes;
    // A chunk's pages are populated by the mapping call (one system call instead of 64 faults: 22 against 36 ms
    // per 16 MiB here); a region's are not, so that its first touch can take a huge page.
    void* map = ::mmap(nullptr, mapped, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | (region ? 0 : MAP_POPULATE),
                       -1, 0);
    if (map == MAP_FAILED) throw std::bad_alloc();
    char* memory = static_cast<char*>(map);
    if (region) {
      const std::uintptr_t at = reinterpret_cast<std::uintptr_t>(map);
      const std::size_t head = (bytes - at % bytes) % bytes;
      if (head > 0) ::munmap(map, head);
      if (mapped - head - bytes > 0) ::munmap(memory + head + bytes, mapped - head - bytes);
      memory += head;
#ifdef MADV_HUGEPAGE
      ::madvise(memory, bytes, MADV_HUGEPAGE);  // a hint: no huge pages is fine too
#endif
    }
    auto* blocks = reinterpret_cast<VoxelBlock*>(memory);
    std::uninitialized_default_construct_n(blocks, std::size_t(n_chunks) * kChunk);  // fresh voxels
    regions.emplace_back(blocks, Unmap{bytes});
    const std::int32_t first = std::int32_t(capacity());
    for (int c = 0; c < n_chunks; ++c) chunks.push_back(blocks + std::size_t(c) * kChunk);
    coord.resize(capacity(), BlockCoord::Zero());
    last_seen.resize(capacity(), 0);
    tier.resize(capacity(), kFree);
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
