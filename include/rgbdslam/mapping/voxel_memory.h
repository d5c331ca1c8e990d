#pragma once
// The memory TSDF voxel pools are made of: 2 MiB regions (one transparent huge page each), kept in a
// process-wide cache when a volume frees them, so that the next volume reuses pages that are already resident.
//
// Why (issue 13, docs/mapping.md "Fifth round"): on the project's virtual machines the first touch of memory the
// guest has not used before costs ~3 ms per 2 MiB (its 512 host pages are faulted in one by one), against
// ~0.2 ms for a region whose pages are resident. A volume growing in the frame loop paid that on the frame
// that grew it; with the cache filled before the first frame it does not.
#include <cstddef>

namespace rgbdslam {

/// Bytes of one voxel region.
inline constexpr std::size_t kVoxelRegionBytes = std::size_t(2) << 20;

/// Maps and faults in regions until the cache holds at least `bytes` (rounded up to whole regions), and lets
/// the cache keep that much of what volumes free from now on (without a prefault a freed region is unmapped).
/// Returns the milliseconds it took.
double prefaultVoxelMemory(std::size_t bytes);

/// Unmaps every cached region (their memory leaves the process); regions freed after this are unmapped too.
void releaseVoxelMemory();

/// Bytes of resident regions in the cache, not held by any volume.
std::size_t cachedVoxelMemoryBytes();

namespace detail {
/// A region for a volume's pool: a cached one if any, else a newly mapped one (2 MiB-aligned, advised for huge
/// pages). Its content is unspecified. Throws std::bad_alloc when the system has no memory for it.
void* takeVoxelRegion();
/// A region a pool no longer uses: cached while the cache is below its limit, else unmapped.
void giveVoxelRegion(void* region);
}  // namespace detail

}  // namespace rgbdslam
