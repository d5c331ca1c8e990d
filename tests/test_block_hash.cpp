// The block hash table against a std::map twin, with heavy collisions.
#include <gtest/gtest.h>

#include <map>
#include <random>

#include "rgbdslam/mapping/block_hash.h"

using namespace rgbdslam;

TEST(BlockHashTable, MatchesStdMapUnderRandomInsertEraseAssign) {
  BlockHashTable table(16);  // tiny start: many rehashes and long clusters
  std::map<BlockCoord, std::int32_t, BlockCoordLess> twin;
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> coord(-6, 6);  // 13^3 keys: most operations hit existing keys
  std::uniform_int_distribution<int> op(0, 9);
  int max_probe = 0;
  for (int i = 0; i < 60000; ++i) {
    const BlockCoord key(coord(rng), coord(rng), coord(rng));
    const int o = op(rng);
    if (o < 5) {
      const bool inserted = table.insert(key, i);
      EXPECT_EQ(inserted, twin.emplace(key, i).second);
    } else if (o < 8) {
      EXPECT_EQ(table.erase(key), twin.erase(key) == 1);
    } else if (o < 9) {
      const bool assigned = table.assign(key, -i - 2);
      const auto it = twin.find(key);
      EXPECT_EQ(assigned, it != twin.end());
      if (it != twin.end()) it->second = -i - 2;
    } else {
      const auto it = twin.find(key);
      EXPECT_EQ(table.find(key), it == twin.end() ? BlockHashTable::kNotFound : it->second);
    }
    ASSERT_EQ(table.size(), twin.size());
    if (i % 1000 == 0) max_probe = std::max(max_probe, table.maxProbeLength());
  }
  for (int x = -6; x <= 6; ++x)
    for (int y = -6; y <= 6; ++y)
      for (int z = -6; z <= 6; ++z) {
        const BlockCoord key(x, y, z);
        const auto it = twin.find(key);
        ASSERT_EQ(table.find(key), it == twin.end() ? BlockHashTable::kNotFound : it->second);
      }
  std::size_t visited = 0;
  table.forEach([&](const BlockCoord& k, std::int32_t v) {
    ++visited;
    EXPECT_EQ(twin.at(k), v);
  });
  EXPECT_EQ(visited, twin.size());
  EXPECT_GT(max_probe, 1) << "the test must exercise collisions";
}

TEST(BlockHashTable, ForcedCollisionsInOneBucketStillResolve) {
  // Keys that share a home bucket in a 16-slot table (found by search), inserted then erased from the
  // middle of their cluster: backward-shift deletion must keep every survivor reachable.
  BlockHashTable table(16);
  std::vector<BlockCoord> same_bucket;
  for (int x = 0; same_bucket.size() < 6; ++x) {
    const BlockCoord k(x, -x, 2 * x);
    if ((BlockHashTable::hash(k) & 15) == (BlockHashTable::hash(BlockCoord(0, 0, 0)) & 15)) same_bucket.push_back(k);
  }
  for (int i = 0; i < 6; ++i) ASSERT_TRUE(table.insert(same_bucket[i], i));
  EXPECT_GE(table.maxProbeLength(), 6);
  EXPECT_FALSE(table.insert(same_bucket[2], 99));
  ASSERT_TRUE(table.erase(same_bucket[1]));
  ASSERT_TRUE(table.erase(same_bucket[3]));
  EXPECT_FALSE(table.erase(same_bucket[3]));
  for (int i = 0; i < 6; ++i)
    EXPECT_EQ(table.find(same_bucket[i]), (i == 1 || i == 3) ? BlockHashTable::kNotFound : i) << i;
}
