#include "rgbdslam/mapping/voxel_memory.h"

#include <sys/mman.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <mutex>
#include <new>
#include <vector>

#include "rgbdslam/core/timer.h"

namespace rgbdslam {
namespace {

struct RegionCache {
  std::mutex mutex;
  std::vector<void*> regions;
  std::size_t limit_bytes = 0;  ///< set by prefaultVoxelMemory(): without it a freed region is unmapped
};

RegionCache& cache() {
  static RegionCache* instance = new RegionCache;  // never destroyed: volumes may outlive static destruction
  return *instance;
}

void* mapRegion() {
  // Cut 2 MiB-aligned out of a mapping twice its size (the rest is unmapped again), so that it can be one huge
  // page: a block is 4 KiB, a page of its own otherwise, and the ray caster's march hops between thousands of
  // blocks per frame (with 4 KiB pages most block changes are a TLB miss, a page walk nested under a hypervisor).
  const std::size_t bytes = kVoxelRegionBytes, mapped = 2 * bytes;
  void* map = ::mmap(nullptr, mapped, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (map == MAP_FAILED) throw std::bad_alloc();
  char* memory = static_cast<char*>(map);
  const std::uintptr_t at = reinterpret_cast<std::uintptr_t>(map);
  const std::size_t head = (bytes - at % bytes) % bytes;
  if (head > 0) ::munmap(map, head);
  if (mapped - head - bytes > 0) ::munmap(memory + head + bytes, mapped - head - bytes);
  memory += head;
#ifdef MADV_HUGEPAGE
  ::madvise(memory, bytes, MADV_HUGEPAGE);  // a hint: no huge pages is fine too
#endif
  return memory;
}

}  // namespace

namespace detail {

void* takeVoxelRegion() {
  RegionCache& c = cache();
  {
    const std::lock_guard lock(c.mutex);
    if (!c.regions.empty()) {
      void* region = c.regions.back();
      c.regions.pop_back();
      return region;
    }
  }
  return mapRegion();
}

void giveVoxelRegion(void* region) {
  if (!region) return;
  RegionCache& c = cache();
  {
    const std::lock_guard lock(c.mutex);
    if ((c.regions.size() + 1) * kVoxelRegionBytes <= c.limit_bytes) {
      c.regions.push_back(region);
      return;
    }
  }
  ::munmap(region, kVoxelRegionBytes);
}

}  // namespace detail

double prefaultVoxelMemory(std::size_t bytes) {
  const Timer timer;
  const std::size_t want = (bytes + kVoxelRegionBytes - 1) / kVoxelRegionBytes;
  RegionCache& c = cache();
  std::size_t have = 0;
  {
    const std::lock_guard lock(c.mutex);
    c.limit_bytes = std::max(c.limit_bytes, want * kVoxelRegionBytes);
    have = c.regions.size();
  }
  std::vector<void*> fresh;
  for (; have + fresh.size() < want;) {
    void* region = nullptr;
    try {
      region = mapRegion();
    } catch (const std::bad_alloc&) {
      break;  // a smaller cache only costs page faults later
    }
    std::memset(region, 1, kVoxelRegionBytes);  // not 0: the stores must reach every page
    asm volatile("" : : "r"(region) : "memory");
    fresh.push_back(region);
  }
  {
    const std::lock_guard lock(c.mutex);
    c.regions.insert(c.regions.end(), fresh.begin(), fresh.end());
  }
  return timer.elapsedMs();
}

void releaseVoxelMemory() {
  RegionCache& c = cache();
  std::vector<void*> regions;
  {
    const std::lock_guard lock(c.mutex);
    regions.swap(c.regions);
    c.limit_bytes = 0;
  }
  for (void* region : regions) ::munmap(region, kVoxelRegionBytes);
}

std::size_t cachedVoxelMemoryBytes() {
  RegionCache& c = cache();
  const std::lock_guard lock(c.mutex);
  return c.regions.size() * kVoxelRegionBytes;
}

}  // namespace rgbdslam
