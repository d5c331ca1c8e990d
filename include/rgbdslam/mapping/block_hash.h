#pragma once
// Spatial hash from voxel-block coordinates to slots (Niessner et al. 2013 voxel hashing, as used by
// InfiniTAM, seed 002 Sect. II "accessed via a hash-table"). Open addressing with linear probing and
// backward-shift deletion: no tombstones, so lookups stay short after many swap-outs. Key and value share one
// 16-byte entry, so a probe touches one cache line.
#include <Eigen/Core>
#include <climits>
#include <cstdint>
#include <vector>

namespace rgbdslam {

using BlockCoord = Eigen::Vector3i;

struct BlockCoordLess {
  bool operator()(const BlockCoord& a, const BlockCoord& b) const {
    if (a.x() != b.x()) return a.x() < b.x();
    if (a.y() != b.y()) return a.y() < b.y();
    return a.z() < b.z();
  }
};

class BlockHashTable {
 public:
  static constexpr std::int32_t kNotFound = -1;
  static constexpr std::int32_t kEmpty = INT32_MIN;  ///< marks a free entry; not a storable value

  explicit BlockHashTable(std::size_t initial_capacity = 1024);

  /// Slot stored for `key`, or kNotFound.
  std::int32_t find(const BlockCoord& key) const {
    std::size_t i = bucketOf(key);
    while (entries_[i].value != kEmpty) {
      if (entries_[i].key == key) return entries_[i].value;
      i = (i + 1) & mask_;
    }
    return kNotFound;
  }
  bool contains(const BlockCoord& key) const { return find(key) != kNotFound; }
  /// Inserts key -> value (any value but kEmpty); returns false (and leaves the table unchanged) when the key is already there.
  bool insert(const BlockCoord& key, std::int32_t value);
  /// Overwrites the value of an existing key; false if absent.
  bool assign(const BlockCoord& key, std::int32_t value);
  /// Removes key; false if absent.
  bool erase(const BlockCoord& key);
  void clear();

  std::size_t size() const { return size_; }
  std::size_t capacity() const { return entries_.size(); }
  /// Heap bytes held by the table (for the memory budget).
  std::size_t bytes() const { return entries_.size() * sizeof(Entry); }
  /// Longest probe sequence of any stored key (1 = no collision), for tests and diagnostics.
  int maxProbeLength() const;

  /// Calls f(key, value) for every entry (unspecified order).
  template <class F>
  void forEach(F&& f) const {
    for (const Entry& e : entries_)
      if (e.value != kEmpty) f(e.key, e.value);
  }

  static std::uint64_t hash(const BlockCoord& key) {
    // splitmix64 finaliser over the packed coordinates: neighbouring blocks land far apart, which linear
    // probing needs (the classic xor-of-primes hash clusters on regular grids).
    std::uint64_t h = std::uint64_t(std::uint32_t(key.x())) * 0x9E3779B97F4A7C15ull;
    h ^= std::uint64_t(std::uint32_t(key.y())) * 0xC2B2AE3D27D4EB4Full;
    h ^= std::uint64_t(std::uint32_t(key.z())) * 0x165667B19E3779F9ull;
    h ^= h >> 31;
    h *= 0xBF58476D1CE4E5B9ull;
    h ^= h >> 27;
    return h;
  }

 private:
  std::size_t bucketOf(const BlockCoord& key) const { return std::size_t(hash(key)) & mask_; }
  void rehash(std::size_t new_capacity);

  struct Entry {
    BlockCoord key = BlockCoord::Zero();
    std::int32_t value = kEmpty;
  };
  std::vector<Entry> entries_;
  std::size_t mask_ = 0;
  std::size_t size_ = 0;
};

}  // namespace rgbdslam
