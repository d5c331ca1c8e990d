#include "rgbdslam/mapping/tsdf_volume.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/uio.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <utility>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"
#include "mapping/integrate_kernels.h"
#include "volume_storage.h"

namespace rgbdslam {

// ---- swap file ---------------------------------------------------------------------------------------------

TsdfVolume::SwapFile::SwapFile(const std::string& dir) {
  const std::string folder = dir.empty() ? std::filesystem::temp_directory_path().string() : dir;
  std::string pattern = (std::filesystem::path(folder) / "rgbdslam-tsdf-XXXXXX").string();
  fd = ::mkstemp(pattern.data());
  if (fd < 0) fail("TSDF swap: cannot create a swap file in {}: {}", folder, std::strerror(errno));
  path = pattern;
  ::unlink(path.c_str());  // the data lives while the descriptor is open, and never outlives the process
}

TsdfVolume::SwapFile::~SwapFile() {
  if (fd >= 0) ::close(fd);
}

std::vector<std::int32_t> TsdfVolume::SwapFile::write(const std::vector<const VoxelBlock*>& blocks) {
  std::vector<std::int32_t> out(blocks.size());
  for (std::int32_t& record : out) {
    if (free_records.empty()) {
      record = std::int32_t(records++);
    } else {
      record = free_records.back();
      free_records.pop_back();
    }
  }
  // A spill moves hundreds of blocks at once: one system call per block cost ~4.5 us each here, most of a
  // spill's 1.7 ms for 378 blocks.
  constexpr std::size_t kMaxIov = 512;  // <= IOV_MAX (1024 on Linux)
  std::vector<iovec> iov;
  for (std::size_t i = 0; i < blocks.size();) {
    std::size_t j = i + 1;
    while (j < blocks.size() && j - i < kMaxIov && out[j] == out[j - 1] + 1) ++j;
    iov.clear();
    for (std::size_t k = i; k < j; ++k) iov.push_back({const_cast<VoxelBlock*>(blocks[k]), sizeof(VoxelBlock)});
    off_t offset = off_t(out[i]) * off_t(sizeof(VoxelBlock));
    for (std::size_t first = 0; first < iov.size();) {
      const ssize_t n = ::pwritev(fd, iov.data() + first, int(iov.size() - first), offset);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) fail("TSDF swap: cannot write {} (deleted swap file): {}", path, std::strerror(errno));
      offset += off_t(n);
      for (std::size_t left = std::size_t(n); left > 0;) {  // a partial write ends inside some block
        if (left >= iov[first].iov_len) {
          left -= iov[first].iov_len;
          ++first;
        } else {
          iov[first].iov_base = static_cast<char*>(iov[first].iov_base) + left;
          iov[first].iov_len -= left;
          left = 0;
        }
      }
    }
    i = j;
  }
  return out;
}

void TsdfVolume::SwapFile::read(std::int32_t record, VoxelBlock& block) const {
  auto* bytes = reinterpret_cast<char*>(&block);
  std::size_t done = 0;
  while (done < sizeof(VoxelBlock)) {
    const ssize_t n = ::pread(fd, bytes + done, sizeof(VoxelBlock) - done,
                              off_t(record) * off_t(sizeof(VoxelBlock)) + off_t(done));
    if (n <= 0) fail("TSDF swap: cannot read record {} of {}: {}", record, path, std::strerror(errno));
    done += std::size_t(n);
  }
}

// ---- volume ------------------------------------------------------------------------------------------------

TsdfVolume::TsdfVolume(const TsdfOptions& options) : options_(options), pool_(std::make_unique<Pool>()) {
  if (!(options_.voxel_size > 0.0f)) fail("TSDF: voxel_size must be > 0 (got {})", options_.voxel_size);
  if (!(options_.truncation >= options_.voxel_size))
    fail("TSDF: truncation ({}) must be at least one voxel ({})", options_.truncation, options_.voxel_size);
  if (options_.max_weight < 1 || options_.max_weight > 255)
    fail("TSDF: max_weight must be in 1..255 (got {})", options_.max_weight);
  if (options_.allocation_stride < 1) fail("TSDF: allocation_stride must be >= 1");
  if (options_.memory_budget_mb < 0) fail("TSDF: memory_budget_mb must be >= 0");
  if (options_.memory_budget_mb > 0) {
    // Each RAM block also costs its hash entries and metadata (~64 bytes with the tables at half load).
    budget_blocks_ = std::max<std::size_t>(
        Pool::kChunk, std::size_t(options_.memory_budget_mb * 1024.0 * 1024.0) / (sizeof(VoxelBlock) + 64));
  }
}

TsdfVolume::~TsdfVolume() = default;

std::size_t TsdfVolume::ramBytes() const {
  return pool_->capacity() * (sizeof(VoxelBlock) + sizeof(BlockCoord) + sizeof(int) + 1) + active_.bytes() +
         host_.bytes() + disk_.bytes();
}

TsdfStats TsdfVolume::stats() const {
  TsdfStats s;
  s.active_blocks = active_.size();
  s.host_blocks = host_.size();
  s.disk_blocks = disk_.size();
  s.ram_bytes = ramBytes();
  s.peak_ram_bytes = std::max(peak_ram_bytes_, s.ram_bytes);
  s.blocks_written_to_disk = written_to_disk_;
  s.blocks_read_from_disk = read_from_disk_;
  s.last_frame_blocks = frame_blocks_.size();
  return s;
}

void TsdfVolume::moveToHost(const BlockCoord& coord, std::int32_t slot) {
  active_.erase(coord);
  host_.insert(coord, slot);
  pool_->tier[slot] = Pool::kHost;
}

void TsdfVolume::moveToDisk(const std::vector<std::int32_t>& slots) {
  if (slots.empty()) return;
  if (!swap_) swap_ = std::make_unique<SwapFile>(options_.swap_dir);
  std::vector<const VoxelBlock*> blocks;
  blocks.reserve(slots.size());
  for (const std::int32_t slot : slots) blocks.push_back(&pool_->block(slot));
  const std::vector<std::int32_t> records = swap_->write(blocks);
  for (std::size_t k = 0; k < slots.size(); ++k) {
    const std::int32_t slot = slots[k];
    const BlockCoord coord = pool_->coord[slot];
    if (pool_->tier[slot] == Pool::kActive) active_.erase(coord);
    else host_.erase(coord);
    disk_.insert(coord, records[k]);
    pool_->release(slot);
    ++written_to_disk_;
  }
}

void TsdfVolume::makeRoom() {
  // Spill to disk in batches (1/16 of the budget) so the sort below is amortised over many allocations:
  // host blocks first, least recently seen first, then active blocks the current frame has not touched.
  const std::size_t target = budget_blocks_ - std::max<std::size_t>(1, budget_blocks_ / 16);
  std::vector<std::int32_t> host, active;
  for (std::int32_t s = 0; s < std::int32_t(pool_->capacity()); ++s) {
    if (pool_->tier[s] == Pool::kHost) host.push_back(s);
    else if (options_.spill_active && pool_->tier[s] == Pool::kActive && pool_->last_seen[s] != frame_)
      active.push_back(s);
  }
  const auto older = [&](std::int32_t a, std::int32_t b) { return pool_->last_seen[a] < pool_->last_seen[b]; };
  std::sort(host.begin(), host.end(), older);
  std::sort(active.begin(), active.end(), older);
  const std::size_t excess = pool_->used > target ? pool_->used - target : 0;
  std::vector<std::int32_t> spill;
  for (const auto* list : {&host, &active})
    for (std::size_t k = 0; k < list->size() && spill.size() < excess; ++k) spill.push_back((*list)[k]);
  if (spill.size() < excess) spill_exhausted_frame_ = frame_;
  moveToDisk(spill);
  // Everything left was touched by this frame (or is active, spill_active false): the pool grows past the budget
  // rather than lose data.
}

std::int32_t TsdfVolume::acquireSlot() {
  // Only host blocks, and with active spilling the active blocks the current frame has not touched, can go. With
  // none of those there is nothing to scan for, which would otherwise cost a scan of the pool per new block: no
  // host blocks without active spilling (the active region alone exceeds the budget), or a scan in this frame
  // that ran out (until the next integration; e.g. the map fusion at the end of a run touches every block).
  const bool spillable = host_.size() > 0 || (options_.spill_active && spill_exhausted_frame_ != frame_);
  if (budget_blocks_ > 0 && pool_->used >= budget_blocks_ && spillable) makeRoom();
  // The pool grows by huge-page regions while one fits the budget (from the first block on), and without active
  // spilling also once the active region alone exceeds it (the pool grows past the budget then anyway) if it
  // already holds a region's worth: a budget smaller than a region keeps the pool in chunks.
  const std::size_t region = std::size_t(Pool::kRegionChunks) * Pool::kChunk;
  return pool_->acquire(budget_blocks_ == 0 || pool_->capacity() + region <= budget_blocks_ ||
                        (!options_.spill_active && pool_->used >= budget_blocks_ && pool_->capacity() >= region));
}

std::int32_t TsdfVolume::activate(const BlockCoord& coord, bool defer_init) {
  std::int32_t slot = host_.find(coord);
  if (slot != BlockHashTable::kNotFound) {
    host_.erase(coord);
  } else {
    slot = acquireSlot();
    const std::int32_t record = disk_.find(coord);
    if (record != BlockHashTable::kNotFound) {
      swap_->read(record, pool_->block(slot));
      swap_->release(record);
      disk_.erase(coord);
      ++read_from_disk_;
    } else if (defer_init) {
      pool_->uninitialised[slot] = 1;
    } else {
      new (&pool_->block(slot)) VoxelBlock{};  // the pool's memory is raw until a block is first activated
    }
    pool_->coord[slot] = coord;
  }
  pool_->tier[slot] = Pool::kActive;
  pool_->last_seen[slot] = frame_;
  active_.insert(coord, slot);
  return slot;
}

VoxelBlock& TsdfVolume::activateBlock(const BlockCoord& coord) {
  std::int32_t slot = active_.find(coord);
  if (slot == BlockHashTable::kNotFound) slot = activate(coord);
  pool_->last_seen[slot] = frame_;
  peak_ram_bytes_ = std::max(peak_ram_bytes_, ramBytes());
  return pool_->block(slot);
}

void TsdfVolume::retireInactive() {
  const int oldest_kept = frame_ - options_.inactive_frames;
  for (std::int32_t s = 0; s < std::int32_t(pool_->capacity()); ++s)
    if (pool_->tier[s] == Pool::kActive && pool_->last_seen[s] < oldest_kept) moveToHost(pool_->coord[s], s);
}

void TsdfVolume::swapOutAll(BlockTier tier) {
  if (tier != BlockTier::Host && tier != BlockTier::Disk) fail("TSDF: swapOutAll needs the Host or Disk tier");
  std::vector<std::int32_t> to_disk;
  for (std::int32_t s = 0; s < std::int32_t(pool_->capacity()); ++s) {
    if (pool_->tier[s] == Pool::kFree) continue;
    if (tier == BlockTier::Disk) to_disk.push_back(s);
    else if (pool_->tier[s] == Pool::kActive) moveToHost(pool_->coord[s], s);
  }
  moveToDisk(to_disk);
  if (tier == BlockTier::Disk) {
    // Nothing is left in RAM: give the pool's chunks and the tables' capacity back (a closed sub-map, whose
    // blocks only meshing will read again, must not keep its voxels' RAM).
    *pool_ = Pool{};
    active_ = BlockHashTable();
    host_ = BlockHashTable();
    std::vector<std::int32_t>().swap(frame_blocks_);
    std::vector<std::vector<RayBlock>>().swap(ray_blocks_);
  }
}

BlockTier TsdfVolume::tierOf(const BlockCoord& coord) const {
  if (active_.contains(coord)) return BlockTier::Active;
  if (host_.contains(coord)) return BlockTier::Host;
  if (disk_.contains(coord)) return BlockTier::Disk;
  return BlockTier::None;
}

const VoxelBlock* TsdfVolume::findBlockAnyTier(const BlockCoord& coord, VoxelBlock& scratch) const {
  if (const VoxelBlock* in_ram = findBlockInRam(coord)) return in_ram;
  const std::int32_t record = disk_.find(coord);
  if (record == BlockHashTable::kNotFound) return nullptr;
  swap_->read(record, scratch);
  return &scratch;
}

const VoxelBlock* TsdfVolume::findBlockInRam(const BlockCoord& coord) const {
  std::int32_t slot = active_.find(coord);
  if (slot == BlockHashTable::kNotFound) slot = host_.find(coord);
  return slot == BlockHashTable::kNotFound ? nullptr : &pool_->block(slot);
}

TsdfVolume::SwappedBlocks::SwappedBlocks(SwappedBlocks&& other) noexcept
    : blocks(std::move(other.blocks)), map_(std::exchange(other.map_, nullptr)),
      map_bytes_(std::exchange(other.map_bytes_, 0)), copies_(std::move(other.copies_)) {}

TsdfVolume::SwappedBlocks::~SwappedBlocks() {
  if (map_) ::munmap(map_, map_bytes_);
}

TsdfVolume::SwappedBlocks TsdfVolume::swappedBlocks() const {
  SwappedBlocks out;
  if (!swap_ || disk_.size() == 0) return out;
  std::vector<std::pair<std::int32_t, BlockCoord>> records;
  records.reserve(disk_.size());
  disk_.forEach([&](const BlockCoord& c, std::int32_t record) { records.emplace_back(record, c); });
  out.blocks.reserve(records.size());
  // The file mapped with MAP_POPULATE: the blocks were written moments ago, so their pages are in the page cache
  // and are mapped in one system call. Copying them instead (a pread per block into fresh memory) took ~0.5 s at
  // the end of 7scenes_500 (44 k blocks, most of it page faults at ~10 us per 4 KiB on this project's machines).
  const std::size_t bytes = std::size_t(swap_->records) * sizeof(VoxelBlock);
  void* map = ::mmap(nullptr, bytes, PROT_READ, MAP_SHARED | MAP_POPULATE, swap_->fd, 0);
  if (map != MAP_FAILED) {
    out.map_ = map, out.map_bytes_ = bytes;
    const auto* base = static_cast<const VoxelBlock*>(map);
    for (const auto& [record, c] : records) out.blocks.emplace_back(c, base + record);
    return out;
  }
  out.copies_.resize(records.size());  // where the file cannot be mapped: copies
  for (std::size_t k = 0; k < records.size(); ++k) {
    swap_->read(records[k].first, out.copies_[k]);
    out.blocks.emplace_back(records[k].second, &out.copies_[k]);
  }
  return out;
}

std::optional<VoxelBlock> TsdfVolume::readBlock(const BlockCoord& coord) const {
  VoxelBlock scratch;
  const VoxelBlock* b = findBlockAnyTier(coord, scratch);
  if (!b) return std::nullopt;
  return *b;
}

std::vector<BlockCoord> TsdfVolume::blockCoords() const {
  std::vector<BlockCoord> coords;
  coords.reserve(active_.size() + host_.size() + disk_.size());
  const auto add = [&](const BlockCoord& c, std::int32_t) { coords.push_back(c); };
  active_.forEach(add);
  host_.forEach(add);
  disk_.forEach(add);
  return coords;
}

bool TsdfVolume::sameGrid(const TsdfOptions& other) const {
  const TsdfOptions& o = options_;
  return o.voxel_size == other.voxel_size && o.truncation == other.truncation && o.max_weight == other.max_weight &&
         o.min_depth == other.min_depth && o.max_depth == other.max_depth &&
         o.allocation_stride == other.allocation_stride && o.integrate_colour == other.integrate_colour;
}

void TsdfVolume::touch(std::int32_t slot) {
  if (pool_->last_seen[slot] != frame_) {
    pool_->last_seen[slot] = frame_;
    frame_blocks_.push_back(slot);
  }
}

std::int32_t TsdfVolume::activateTouched(const BlockCoord& coord) {
  std::int32_t slot = active_.find(coord);
  if (slot == BlockHashTable::kNotFound) {
    slot = activate(coord, /*defer_init=*/true);  // initialised by the integration pass, in parallel
    pool_->last_seen[slot] = frame_ - 1;  // marked below, like any block first seen in this frame
  }
  touch(slot);
  return slot;
}

void TsdfVolume::integrate(const DepthImage& depth, const ColourImage& colour, const PinholeCamera& camera,
                           const Eigen::Isometry3d& T_volume_cam, TsdfVolume* twin) {
  if (twin == this) fail("TSDF integrate: a volume cannot be its own twin");
  if (twin && !sameGrid(twin->options_))
    fail("TSDF integrate: the twin volume's grid options differ (voxel size {} / {}, truncation {} / {})",
         options_.voxel_size, twin->options_.voxel_size, options_.truncation, twin->options_.truncation);
  if (depth.width() != camera.width || depth.height() != camera.height)
    fail("TSDF integrate: depth image is {}x{} but the camera is {}x{}", depth.width(), depth.height(), camera.width,
         camera.height);
  if (!T_volume_cam.matrix().allFinite()) fail("TSDF integrate: non-finite camera pose");
  const bool use_colour = options_.integrate_colour && colour.width() == depth.width() &&
                          colour.height() == depth.height();
  ++frame_;
  const float mu = options_.truncation, vs = options_.voxel_size, inv_bs = 1.0f / blockSize();
  const float fx = float(camera.fx), fy = float(camera.fy), cx = float(camera.cx), cy = float(camera.cy);
  const float min_d = options_.min_depth, max_d = options_.max_depth;
  const int w = depth.width(), h = depth.height();
  const Eigen::Matrix3f R_vc = T_volume_cam.linear().cast<float>();
  const Eigen::Vector3f t_vc = T_volume_cam.translation().cast<float>();

  // 1. Allocation (InfiniTAM step 2): the blocks each ray crosses within +-mu of its measurement. A block spans
  // many pixels, so a subset of the rays finds them all; samples every half block along the band.
  const int stride = options_.allocation_stride;
  const int rows = (h + stride - 1) / stride;
  ray_blocks_.resize(rows);
  const int band_samples = int(std::ceil(2.0f * mu * inv_bs * 2.0f)) + 1;
  const float band_step = 2.0f * mu / float(band_samples - 1);
  integrate_kernels::AllocationRow alloc;
  alloc.w = w, alloc.stride = stride, alloc.band_samples = band_samples;
  alloc.fx = fx, alloc.fy = fy, alloc.cx = cx, alloc.cy = cy;
  alloc.min_depth = min_d, alloc.max_depth = max_d;
  for (int i = 0; i < 3; ++i) {
    alloc.t[i] = t_vc[i];
    for (int j = 0; j < 3; ++j) alloc.R[i][j] = R_vc(i, j);
  }
  alloc.mu = mu, alloc.band_step = band_step, alloc.inv_block = inv_bs;
  parallelFor(0, rows, [&](int r) {
    std::vector<RayBlock>& out = ray_blocks_[r];
    out.clear();
    // The samples' blocks, computed for the whole row at once (vectorised over rays).
    thread_local integrate_kernels::AllocationSamples samples;
    integrate_kernels::AllocationRow row = alloc;
    row.v = r * stride;
    row.depth = depth.row(row.v);
    integrate_kernels::allocationSamples(row, samples);
    // A row's rays share most of their blocks (~30 distinct of ~1000 samples): the samples in the block of the
    // previous ray's same sample are passed over (samples.fresh, found by the kernel), a small direct-mapped set
    // of recent blocks drops most other repeats, and the rest are looked up here, in parallel, so that the
    // serial pass below sees each block about once per row instead of once per sample. Only repeats are
    // dropped, so the blocks' first occurrences, and the allocation order, do not depend on these filters.
    std::array<BlockCoord, 64> recent;
    recent.fill(BlockCoord::Constant(std::numeric_limits<int>::min()));
    for (int j = 0; j < samples.rays; ++j) {
      const std::uint32_t fresh = samples.fresh[j];  // 0 for an invalid ray
      if (fresh == 0) continue;
      BlockCoord last(std::numeric_limits<int>::min(), 0, 0);
      for (int k = 0; k < band_samples; ++k) {
        if (k < 32 && !((fresh >> k) & 1u)) continue;
        const std::size_t at = std::size_t(k) * samples.padded + j;
        const BlockCoord b(samples.x[at], samples.y[at], samples.z[at]);
        if (b == last) continue;
        last = b;
        BlockCoord& seen = recent[BlockHashTable::hash(b) & 63u];
        if (seen == b) continue;
        seen = b;
        out.push_back({b, active_.find(b)});
      }
    }
  });
  frame_blocks_.clear();
  // Blocks already active are marked first: an allocation over the memory budget may spill any active block
  // this frame has not marked yet.
  for (const auto& row : ray_blocks_)
    for (const RayBlock& rb : row)
      if (rb.slot != BlockHashTable::kNotFound) touch(rb.slot);
  for (const auto& row : ray_blocks_)
    for (const RayBlock& rb : row)
      if (rb.slot == BlockHashTable::kNotFound) activateTouched(rb.coord);  // another row may have allocated it

  // The twin (a second volume on this grid: the back-end's open sub-map, issue 17) gets the same blocks, found
  // or allocated in its own tables by the same rule, so that it ends as if it had integrated the frame itself.
  twin_slots_.clear();
  if (twin) {
    ++twin->frame_;
    twin->frame_blocks_.clear();
    twin_slots_.resize(frame_blocks_.size());
    // The lookups in parallel (the table is only read), the marking in order.
    parallelFor(0, int(frame_blocks_.size()), [&](int i) {
      twin_slots_[i] = twin->active_.find(pool_->coord[frame_blocks_[i]]);
    }, 256);
    for (const std::int32_t slot : twin_slots_)
      if (slot != BlockHashTable::kNotFound) twin->touch(slot);
    for (std::size_t i = 0; i < frame_blocks_.size(); ++i)
      if (twin_slots_[i] == BlockHashTable::kNotFound)
        twin_slots_[i] = twin->activateTouched(pool_->coord[frame_blocks_[i]]);
  }

  // 2. Integration (KinectFusion Eq. 9-13): projective signed distance eta = depth - z of each voxel of the
  // touched blocks, truncated to mu and averaged with weight capped at max_weight.
  const Eigen::Isometry3f T_cam_volume = T_volume_cam.inverse().cast<float>();
  const Eigen::Matrix3f R_cv = T_cam_volume.linear();
  const Eigen::Vector3f t_cv = T_cam_volume.translation();
  const Eigen::Vector3f step_x = R_cv.col(0) * vs, step_y = R_cv.col(1) * vs, step_z = R_cv.col(2) * vs;
  integrate_kernels::FrameView view;
  view.depth = depth.data();
  view.colour = use_colour ? colour.data() : nullptr;
  view.w = w, view.h = h;
  view.fx = fx, view.fy = fy, view.cx = cx, view.cy = cy;
  view.min_depth = min_d, view.max_depth = max_d;
  view.mu = mu, view.inv_mu = 1.0f / mu;
  view.max_weight = options_.max_weight;
  parallelFor(0, int(frame_blocks_.size()), [&](int i) {
    const std::int32_t slot = frame_blocks_[i];
    const Eigen::Vector3f origin = (pool_->coord[slot] * kBlockSide).cast<float>() * vs;
    const Eigen::Vector3f pc_block = R_cv * origin + t_cv;
    integrate_kernels::BlockInCamera b;
    for (int c = 0; c < 3; ++c)
      b.origin[c] = pc_block[c], b.step_x[c] = step_x[c], b.step_y[c] = step_y[c], b.step_z[c] = step_z[c];
    // The blocks this frame allocated get their fresh voxels here, by the thread that updates them next (the
    // serial allocation pass would write 4 KiB per block on one core: ~4000 blocks at a sub-map's start).
    const auto initialise = [](Pool& pool, std::int32_t s) {
      if (!pool.uninitialised[s]) return;
      new (&pool.block(s)) VoxelBlock{};
      pool.uninitialised[s] = 0;
    };
    initialise(*pool_, slot);
    Voxel* twin_voxels = nullptr;
    if (twin) {
      initialise(*twin->pool_, twin_slots_[i]);
      twin_voxels = twin->pool_->block(twin_slots_[i]).voxels.data();
    }
    integrate_kernels::integrateBlock(pool_->block(slot).voxels.data(), b, view, twin_voxels);
  }, 4);

  // 3. Swapping (InfiniTAM step 4): the blocks out of view for a while leave the active table.
  for (TsdfVolume* v : {this, twin}) {
    if (!v) continue;
    if (v->options_.inactive_frames > 0 && v->frame_ % 8 == 0) v->retireInactive();
    v->peak_ram_bytes_ = std::max(v->peak_ram_bytes_, v->ramBytes());
  }
}

}  // namespace rgbdslam
