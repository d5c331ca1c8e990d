// The TSDF frame-to-model tracker against exact synthetic ground truth.
#include <gtest/gtest.h>

#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/odometry/frame_to_model.h"
#include "rgbdslam/synth/generator.h"

using namespace rgbdslam;

namespace {

double trackRoom(const std::string& noise, int frames, int blank_frame = -1) {
  synth::SynthOptions so;
  so.frames = frames;
  so.noise = noise;
  so.seed = 2;
  const synth::Generator gen(so);
  TrackerConfig config;
  EXPECT_EQ(config.name, "tsdf");  // the default
  auto tracker = makeTracker(config, gen.sensor().camera);
  Trajectory est;
  for (int k = 0; k < frames; ++k) {
    RgbdFrame f = gen.render(k);
    if (k == blank_frame) f.depth.fill(0.0f);
    const TrackingResult r = tracker->track(f);
    EXPECT_TRUE(r.T_world_cam.matrix().allFinite());
    EXPECT_EQ(r.tracked, k != blank_frame) << k << ": " << r.message;
    est.push_back({gen.timestamp(k), r.T_world_cam});
  }
  const auto* f2m = dynamic_cast<const FrameToModelTracker*>(tracker.get());
  EXPECT_NE(f2m, nullptr);
  if (f2m) {
    EXPECT_EQ(f2m->volume().integratedFrames(), frames - (blank_frame >= 0 ? 1 : 0));
  }
  return computeAte(gen.groundTruth(), est).error.rmse;
}

}  // namespace

TEST(FrameToModelTracker, NoiselessRoomAteBelowFiveMillimetres) {
  const double ate = trackRoom("none", 15);
  std::printf("frame-to-model, noiseless room: ATE rmse %.5f m\n", ate);
  EXPECT_LT(ate, 0.005);
}

TEST(FrameToModelTracker, KinectNoiseRoomAteBelowOneCentimetre) {
  const double ate = trackRoom("kinect", 15);
  std::printf("frame-to-model, kinect-noise room: ATE rmse %.5f m\n", ate);
  EXPECT_LT(ate, 0.01);
}

TEST(FrameToModelTracker, BlankFrameFailsAndIsNotIntegrated) {
  const double ate = trackRoom("none", 8, 4);
  EXPECT_LT(ate, 0.005);
}
