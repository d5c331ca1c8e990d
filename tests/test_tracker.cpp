// The frame-to-frame projective ICP tracker against exact synthetic ground truth.
#include <gtest/gtest.h>

#include "rgbdslam/core/error.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/odometry/tracker.h"
#include "rgbdslam/synth/generator.h"

using namespace rgbdslam;

namespace {

Trajectory trackAll(const synth::Generator& gen, const TrackerConfig& config, int* failures = nullptr) {
  auto tracker = makeTracker(config, gen.sensor().camera);
  Trajectory est;
  for (int k = 0; k < gen.frames(); ++k) {
    const TrackingResult r = tracker->track(gen.render(k));
    EXPECT_TRUE(se3::isValid(r.T_world_cam, 1e-6)) << "frame " << k;
    if (failures && !r.tracked) ++*failures;
    est.push_back({gen.timestamp(k), r.T_world_cam});
  }
  return est;
}

}  // namespace

TEST(FrameToFrameTracker, NoiselessRoomAteBelowOneCentimetre) {
  synth::SynthOptions so;
  so.scene = "room";
  so.trajectory = "handheld";
  so.frames = 100;
  so.noise = "none";
  const synth::Generator gen(so);
  int failures = 0;
  const Trajectory est = trackAll(gen, TrackerConfig{}, &failures);
  const AteResult ate = computeAte(gen.groundTruth(), est);
  EXPECT_EQ(ate.pairs, 100u);
  EXPECT_LT(ate.error.rmse, 0.01);  // the bar; see the log line for the value reached
  EXPECT_EQ(failures, 0);
  std::printf("noiseless room, handheld: ATE rmse %.5f m, max %.5f m\n", ate.error.rmse, ate.error.max);
}

TEST(FrameToFrameTracker, KinectNoiseRoomStaysAccurate) {
  synth::SynthOptions so;
  so.frames = 60;
  so.noise = "kinect";
  so.seed = 3;
  const synth::Generator gen(so);
  const Trajectory est = trackAll(gen, TrackerConfig{});
  const AteResult ate = computeAte(gen.groundTruth(), est);
  EXPECT_LT(ate.error.rmse, 0.02);
  std::printf("kinect-noise room, handheld: ATE rmse %.5f m\n", ate.error.rmse);
}

TEST(FrameToFrameTracker, ConstantVelocityBeatsNoPriorOnFastRotation) {
  synth::SynthOptions so;
  so.trajectory = "fast-rotation";
  so.frames = 40;
  const synth::Generator gen(so);
  TrackerConfig cv, none;
  none.motion_model = MotionModelKind::None;
  const double ate_cv = computeAte(gen.groundTruth(), trackAll(gen, cv)).error.rmse;
  const double ate_none = computeAte(gen.groundTruth(), trackAll(gen, none)).error.rmse;
  std::printf("fast rotation: ATE constant-velocity %.5f m, no prior %.5f m\n", ate_cv, ate_none);
  EXPECT_LT(ate_cv, 0.03);
  EXPECT_LE(ate_cv, ate_none * 1.05);
}

TEST(FrameToFrameTracker, BlankFrameIsAFailureNotACrash) {
  synth::SynthOptions so;
  so.frames = 10;
  const synth::Generator gen(so);
  auto tracker = makeTracker(TrackerConfig{}, gen.sensor().camera);
  for (int k = 0; k < 10; ++k) {
    RgbdFrame f = gen.render(k);
    if (k == 5) f.depth.fill(0.0f);  // no valid depth at all
    const TrackingResult r = tracker->track(f);
    EXPECT_TRUE(r.T_world_cam.matrix().allFinite());
    EXPECT_EQ(r.tracked, k != 5) << k;
  }
}

TEST(TrackerFactory, UnknownNameListsKnownOnes) {
  TrackerConfig c;
  c.name = "nope";
  try {
    makeTracker(c, sensorPreset("tum_fr1").camera);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("icp-p2l-projective"), std::string::npos);
  }
}
