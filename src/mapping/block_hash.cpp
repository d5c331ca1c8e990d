#include "rgbdslam/mapping/block_hash.h"

#include <algorithm>

#include "rgbdslam/core/error.h"

namespace rgbdslam {

BlockHashTable::BlockHashTable(std::size_t initial_capacity) {
  std::size_t capacity = 16;
  while (capacity < initial_capacity) capacity *= 2;
  entries_.assign(capacity, Entry{});
  mask_ = capacity - 1;
}

bool BlockHashTable::insert(const BlockCoord& key, std::int32_t value) {
  if (value == kEmpty) fail("BlockHashTable: {} is reserved for empty entries", value);
  if (2 * (size_ + 1) > entries_.size()) rehash(entries_.size() * 2);  // load factor <= 1/2 keeps probes short
  std::size_t i = bucketOf(key);
  while (entries_[i].value != kEmpty) {
    if (entries_[i].key == key) return false;
    i = (i + 1) & mask_;
  }
  entries_[i] = Entry{key, value};
  ++size_;
  return true;
}

bool BlockHashTable::assign(const BlockCoord& key, std::int32_t value) {
  if (value == kEmpty) fail("BlockHashTable: {} is reserved for empty entries", value);
  std::size_t i = bucketOf(key);
  while (entries_[i].value != kEmpty) {
    if (entries_[i].key == key) {
      entries_[i].value = value;
      return true;
    }
    i = (i + 1) & mask_;
  }
  return false;
}

bool BlockHashTable::erase(const BlockCoord& key) {
  std::size_t i = bucketOf(key);
  while (entries_[i].value != kEmpty && entries_[i].key != key) i = (i + 1) & mask_;
  if (entries_[i].value == kEmpty) return false;
  // Backward-shift deletion (Knuth 6.4 Algorithm R): move later members of the cluster into the hole when
  // their home bucket does not lie cyclically in (hole, j].
  std::size_t hole = i, j = i;
  while (true) {
    j = (j + 1) & mask_;
    if (entries_[j].value == kEmpty) break;
    const std::size_t home = bucketOf(entries_[j].key);
    const bool home_in_range = hole <= j ? (home > hole && home <= j) : (home > hole || home <= j);
    if (home_in_range) continue;
    entries_[hole] = entries_[j];
    hole = j;
  }
  entries_[hole] = Entry{};
  --size_;
  return true;
}

void BlockHashTable::clear() {
  std::fill(entries_.begin(), entries_.end(), Entry{});
  size_ = 0;
}

int BlockHashTable::maxProbeLength() const {
  int longest = 0;
  for (std::size_t i = 0; i < entries_.size(); ++i) {
    if (entries_[i].value == kEmpty) continue;
    const std::size_t home = bucketOf(entries_[i].key);
    longest = std::max(longest, int(((i - home) & mask_) + 1));
  }
  return longest;
}

void BlockHashTable::rehash(std::size_t new_capacity) {
  std::vector<Entry> old = std::move(entries_);
  entries_.assign(new_capacity, Entry{});
  mask_ = new_capacity - 1;
  size_ = 0;
  for (const Entry& e : old)
    if (e.value != kEmpty) insert(e.key, e.value);
}

}  // namespace rgbdslam
