// BoundedQueue: FIFO order, capacity, non-blocking pushes, close semantics, and many producers/consumers.
#include <gtest/gtest.h>

#include <atomic>
#include <numeric>
#include <thread>
#include <vector>

#include "rgbdslam/backend/bounded_queue.h"
#include "rgbdslam/core/error.h"

using namespace rgbdslam;

TEST(BoundedQueue, FifoAndCapacity) {
  BoundedQueue<int> q(3);
  EXPECT_EQ(q.capacity(), 3u);
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(q.push(i));
  int extra = 7;
  EXPECT_FALSE(q.tryPush(extra));  // full: never waits
  EXPECT_EQ(extra, 7);             // left untouched
  EXPECT_EQ(q.size(), 3u);
  EXPECT_EQ(q.maxSize(), 3u);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(q.pop().value(), i);
  EXPECT_FALSE(q.tryPop().has_value());
  EXPECT_TRUE(q.tryPush(extra));
  EXPECT_EQ(q.tryPop().value(), 7);
  EXPECT_EQ(q.pushes(), 4u);
  EXPECT_DOUBLE_EQ(q.meanSizeAtPush(), (1 + 2 + 3 + 1) / 4.0);
}

TEST(BoundedQueue, CloseDrainsThenEnds) {
  BoundedQueue<int> q(4);
  q.push(1);
  q.push(2);
  q.close();
  EXPECT_TRUE(q.closed());
  EXPECT_FALSE(q.push(3));
  int x = 4;
  EXPECT_FALSE(q.tryPush(x));
  EXPECT_EQ(q.pop().value(), 1);
  EXPECT_EQ(q.pop().value(), 2);
  EXPECT_FALSE(q.pop().has_value());
}

TEST(BoundedQueue, CloseWakesBlockedProducerAndConsumer) {
  BoundedQueue<int> full(1), empty(1);
  full.push(0);
  std::atomic<int> results{0};
  std::thread producer([&] { results += full.push(1) ? 100 : 1; });
  std::thread consumer([&] { results += empty.pop().has_value() ? 100 : 1; });
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  full.close();
  empty.close();
  producer.join();
  consumer.join();
  EXPECT_EQ(results.load(), 2);  // both woke up empty-handed
}

TEST(BoundedQueue, ManyProducersConsumersDeliverEverythingOnce) {
  BoundedQueue<int> q(2);
  constexpr int kPerProducer = 2000, kProducers = 3, kConsumers = 2;
  std::vector<std::thread> producers, consumers;
  std::vector<std::vector<int>> got(kConsumers);
  for (int p = 0; p < kProducers; ++p)
    producers.emplace_back([&, p] {
      for (int i = 0; i < kPerProducer; ++i) ASSERT_TRUE(q.push(p * kPerProducer + i));
    });
  for (int c = 0; c < kConsumers; ++c)
    consumers.emplace_back([&, c] {
      while (auto v = q.pop()) got[c].push_back(*v);
    });
  for (auto& t : producers) t.join();
  q.close();
  for (auto& t : consumers) t.join();
  std::vector<int> all;
  for (const auto& g : got) all.insert(all.end(), g.begin(), g.end());
  std::sort(all.begin(), all.end());
  std::vector<int> expected(kPerProducer * kProducers);
  std::iota(expected.begin(), expected.end(), 0);
  EXPECT_EQ(all, expected);
  EXPECT_LE(q.maxSize(), 2u);
  // Each consumer sees one producer's items in the order they were pushed.
  for (const auto& g : got)
    for (int p = 0; p < kProducers; ++p) {
      int last = -1;
      for (int v : g)
        if (v / kPerProducer == p) {
          EXPECT_GT(v, last);
          last = v;
        }
    }
}

TEST(BoundedQueue, ZeroCapacityIsAnError) { EXPECT_THROW(BoundedQueue<int>(0), Error); }
