#include "rgbdslam/mapping/block_hash.h"

#include <algorithm>

namespace rgbdslam {

BlockHashTable::BlockHashTable(std::size_t initial_capacity) {
  std::size_t capacity = 16;
  while (capacity < initial_capacity) capacity *= 2;
  keys_.assign(capacity, BlockCoord::Zero());
  values_.assign(capacity, kNotFound);
  used_.assign(capacity, 0);
  mask_ = capacity - 1;
}

bool BlockHashTable::insert(const BlockCoord& key, std::int32_t value) {
  if (2 * (size_ + 1) > keys_.size()) rehash(keys_.size() * 2);  // load factor <= 1/2 keeps probes short
  std::size_t i = bucketOf(key);
  while (used_[i]) {
    if (keys_[i] == key) return false;
    i = (i + 1) & mask_;
  }
  used_[i] = 1;
  keys_[i] = key;
  values_[i] = value;
  ++size_;
  return true;
}

bool BlockHashTable::assign(const BlockCoord& key, std::int32_t value) {
  std::size_t i = bucketOf(key);
  while (used_[i]) {
    if (keys_[i] == key) {
      values_[i] = value;
      return true;
    }
    i = (i + 1) & mask_;
  }
  return false;
}

bool BlockHashTable::erase(const BlockCoord& key) {
  std::size_t i = bucketOf(key);
  while (used_[i] && keys_[i] != key) i = (i + 1) & mask_;
  if (!used_[i]) return false;
  // Backward-shift deletion (Knuth 6.4 Algorithm R): move later members of the cluster into the hole when
  // their home bucket does not lie cyclically in (hole, j].
  std::size_t hole = i, j = i;
  while (true) {
    j = (j + 1) & mask_;
    if (!used_[j]) break;
    const std::size_t home = bucketOf(keys_[j]);
    const bool home_in_range = hole <= j ? (home > hole && home <= j) : (home > hole || home <= j);
    if (home_in_range) continue;
    keys_[hole] = keys_[j];
    values_[hole] = values_[j];
    hole = j;
  }
  used_[hole] = 0;
  values_[hole] = kNotFound;
  --size_;
  return true;
}

void BlockHashTable::clear() {
  std::fill(used_.begin(), used_.end(), 0);
  size_ = 0;
}

int BlockHashTable::maxProbeLength() const {
  int longest = 0;
  for (std::size_t i = 0; i < keys_.size(); ++i) {
    if (!used_[i]) continue;
    const std::size_t home = bucketOf(keys_[i]);
    longest = std::max(longest, int(((i - home) & mask_) + 1));
  }
  return longest;
}

void BlockHashTable::rehash(std::size_t new_capacity) {
  std::vector<BlockCoord> old_keys = std::move(keys_);
  std::vector<std::int32_t> old_values = std::move(values_);
  std::vector<std::uint8_t> old_used = std::move(used_);
  keys_.assign(new_capacity, BlockCoord::Zero());
  values_.assign(new_capacity, kNotFound);
  used_.assign(new_capacity, 0);
  mask_ = new_capacity - 1;
  size_ = 0;
  for (std::size_t i = 0; i < old_keys.size(); ++i)
    if (old_used[i]) insert(old_keys[i], old_values[i]);
}

}  // namespace rgbdslam
