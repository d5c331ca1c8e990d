// SyntheticFrameSource: frames rendered on the fly equal the generator's frames, and (with the default depth
// quantisation) the frames TumDataset reads back from the sequence writeSequence() puts on disk.
#include <gtest/gtest.h>

#include <cmath>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/frame_source.h"
#include "rgbdslam/synth/synthetic_source.h"
#include "test_util.h"

namespace rgbdslam::synth {
namespace {

template <class T>
void expectSameImage(const Image<T>& a, const Image<T>& b, const std::string& what) {
  ASSERT_EQ(a.width(), b.width()) << what;
  ASSERT_EQ(a.height(), b.height()) << what;
  std::size_t differing = 0;
  for (int v = 0; v < a.height(); ++v)
    for (int u = 0; u < a.width(); ++u)
      if (!(a.row(v)[u] == b.row(v)[u])) ++differing;
  EXPECT_EQ(differing, 0u) << what;
}

SynthOptions corridorLoop() {
  SynthOptions o;
  o.scene = "corridor";
  o.trajectory = "loop";
  o.frames = 5;
  o.seed = 7;
  o.noise = "kinect";
  return o;
}

TEST(SyntheticSource, SpecParsing) {
  SynthOptions defaults;
  defaults.frames = 12;
  const SynthOptions a = parseSyntheticSpec("synthetic", defaults);
  EXPECT_EQ(a.scene, "room");
  EXPECT_EQ(a.trajectory, "handheld");
  EXPECT_EQ(a.frames, 12);
  const SynthOptions b = parseSyntheticSpec("synthetic:corridor:loop", defaults);
  EXPECT_EQ(b.scene, "corridor");
  EXPECT_EQ(b.trajectory, "loop");
  EXPECT_EQ(parseSyntheticSpec("synthetic::loop").scene, "room");
  EXPECT_TRUE(isSyntheticSpec("synthetic:poster"));
  EXPECT_FALSE(isSyntheticSpec("synthetically"));
  EXPECT_FALSE(isSyntheticSpec("/data/synthetic"));
  EXPECT_THROW(parseSyntheticSpec("synthetic:room:loop:extra"), Error);
  EXPECT_THROW(parseSyntheticSpec("folder"), Error);
  SynthOptions bad = corridorLoop();
  bad.scene = "nope";
  EXPECT_THROW(SyntheticFrameSource{bad}, Error);
}

TEST(SyntheticSource, UnquantisedFramesAreTheGeneratorsFrames) {
  const SynthOptions o = corridorLoop();
  SyntheticSourceOptions so;
  so.quantise_depth = false;
  const SyntheticFrameSource source(o, so);
  const Generator g(o);
  ASSERT_EQ(source.size(), 5u);
  EXPECT_EQ(source.name(), "synthetic:corridor:loop");
  EXPECT_EQ(source.sensor().camera.fx, g.sensor().camera.fx);
  ASSERT_TRUE(source.groundTruth().has_value());
  ASSERT_EQ(source.groundTruth()->size(), g.groundTruth().size());
  for (std::size_t k = 0; k < source.size(); ++k) {
    const RgbdFrame a = source.load(k), b = g.render(int(k));
    EXPECT_EQ(a.index, int(k));
    EXPECT_EQ(a.timestamp, b.timestamp);
    EXPECT_EQ(a.timestamp, (*source.groundTruth())[k].timestamp);
    EXPECT_TRUE((*source.groundTruth())[k].T_world_cam.isApprox(g.groundTruth()[k].T_world_cam, 0.0));
    expectSameImage(a.depth, b.depth, "depth " + std::to_string(k));
    expectSameImage(a.colour, b.colour, "colour " + std::to_string(k));
  }
  EXPECT_THROW(source.load(5), Error);
}

TEST(SyntheticSource, QuantisedFramesEqualTheWrittenSequenceReadBack) {
  const SynthOptions o = corridorLoop();
  const auto dir = test::tempDir() / "seq";
  writeSequence(o, dir.string());
  const TumFrameSource disk(dir.string());
  const SyntheticFrameSource memory(o);
  ASSERT_EQ(disk.size(), memory.size());
  ASSERT_TRUE(disk.groundTruth() && memory.groundTruth());
  const Generator g(o);
  for (std::size_t k = 0; k < memory.size(); ++k) {
    const RgbdFrame a = memory.load(k), b = disk.load(k);
    EXPECT_EQ(a.timestamp, b.timestamp) << k;
    expectSameImage(a.depth, b.depth, "depth " + std::to_string(k));
    expectSameImage(a.colour, b.colour, "colour " + std::to_string(k));
    // The round trip moves depth by at most half a quantisation step (0.1 mm at 5000/m), and keeps holes.
    const RgbdFrame exact = g.render(int(k));
    float worst = 0;
    for (int v = 0; v < a.depth.height(); ++v)
      for (int u = 0; u < a.depth.width(); ++u) {
        EXPECT_EQ(exact.depth.row(v)[u] == 0.0f, a.depth.row(v)[u] == 0.0f);
        worst = std::max(worst, std::abs(exact.depth.row(v)[u] - a.depth.row(v)[u]));
      }
    EXPECT_LE(worst, 0.5f / 5000.0f + 1e-6f) << k;
    // Ground truth through the 9-decimal text file: equal to well below a micrometre.
    EXPECT_EQ((*disk.groundTruth())[k].timestamp, (*memory.groundTruth())[k].timestamp);
    EXPECT_LT(((*disk.groundTruth())[k].T_world_cam.translation() - (*memory.groundTruth())[k].T_world_cam.translation()).norm(),
              1e-8);
  }
}

TEST(SyntheticSource, CameraOverrideMustMatchTheRenderedSize) {
  SyntheticSourceOptions so;
  so.camera = sensorPreset("tum_fr1");
  so.camera_source = "--camera tum_fr1";
  const SyntheticFrameSource source(corridorLoop(), so);
  EXPECT_EQ(source.sensorSource(), "--camera tum_fr1");
  EXPECT_EQ(source.sensor().camera.fx, sensorPreset("tum_fr1").camera.fx);
  SensorConfig small = sensorPreset("tum_fr1");
  small.camera.width = 320;
  so.camera = small;
  EXPECT_NE(test::errorOf([&] { SyntheticFrameSource s(corridorLoop(), so); }).find("640x480"), std::string::npos);
}

}  // namespace
}  // namespace rgbdslam::synth
