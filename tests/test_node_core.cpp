// rgbdslam_node's ROS-free half (ros/node_core.h): the Slam facade on a worker thread behind a bounded queue.
// When the worker falls behind, newer frames are dropped and counted, never queued without bound.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>

#include "../ros/node_core.h"
#include "rgbdslam/synth/generator.h"

namespace rgbdslam {
namespace {

node::Frame toNodeFrame(const RgbdFrame& f) {
  node::Frame out;
  out.stamp = f.timestamp;
  out.width = f.depth.width();
  out.height = f.depth.height();
  out.depth.assign(f.depth.data(), f.depth.data() + f.depth.size());
  for (int v = 0; v < f.colour.height(); ++v)
    for (int u = 0; u < f.colour.width(); ++u) {
      const Rgb8 c = f.colour(u, v);
      out.rgb.insert(out.rgb.end(), {c.r, c.g, c.b});
    }
  return out;
}

TEST(NodeCore, DropsAndCountsFramesWhileTheWorkerIsBehind) {
  synth::SynthOptions so;
  so.frames = 12;
  const synth::Generator gen(so);
  const PinholeCamera& cam = gen.sensor().camera;
  node::Core core({{"backend: {enabled: false}", "test"}}, 1);
  core.start({cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, {}});
  std::atomic<int> poses{0};
  // A slow consumer: every processed frame takes at least 200 ms, while frames arrive all at once.
  core.onPose([&](const node::Pose&) {
    ++poses;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  });
  int refused = 0;
  for (int k = 0; k < so.frames; ++k) refused += !core.push(toNodeFrame(gen.render(k)));
  core.stop();
  const node::Stats s = core.stats();
  EXPECT_EQ(s.received, std::size_t(so.frames));
  EXPECT_GT(s.dropped, 0u) << "a queue of 1 behind a 200 ms worker must drop";
  EXPECT_EQ(s.dropped, std::size_t(refused));
  EXPECT_EQ(s.processed + s.dropped, s.received);
  EXPECT_EQ(poses.load(), int(s.processed));
}

}  // namespace
}  // namespace rgbdslam
