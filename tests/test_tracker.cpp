// The frame-to-frame projective ICP tracker against exact synthetic ground truth.
#include <gtest/gtest.h>

#include "rgbdslam/core/error.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/odometry/tracker.h"
#include "rgbdslam/synth/generator.h"
#include "synth_fixture.h"

using namespace rgbdslam;
using test::trackAll;

namespace {

/// The projective frame-to-frame tracker (no longer the default since the TSDF tracker became it).
TrackerConfig frameToFrame() {
  TrackerConfig c;
  c.name = "icp-p2l-projective";
  return c;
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
  const Trajectory est = trackAll(gen, frameToFrame(), &failures);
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
  const Trajectory est = trackAll(gen, frameToFrame());
  const AteResult ate = computeAte(gen.groundTruth(), est);
  EXPECT_LT(ate.error.rmse, 0.02);
  std::printf("kinect-noise room, handheld: ATE rmse %.5f m\n", ate.error.rmse);
}

TEST(FrameToFrameTracker, ConstantVelocityBeatsNoPriorOnFastRotation) {
  synth::SynthOptions so;
  so.trajectory = "fast-rotation";
  so.frames = 40;
  const synth::Generator gen(so);
  TrackerConfig cv = frameToFrame(), none = frameToFrame();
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
  auto tracker = makeTracker(frameToFrame(), gen.sensor().camera);
  for (int k = 0; k < 10; ++k) {
    RgbdFrame f = gen.render(k);
    if (k == 5) f.depth.fill(0.0f);  // no valid depth at all
    const TrackingResult r = trackAndCommit(*tracker, f);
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

TEST(LandmarkIcpTrackers, EveryFamilyTracksTheNoiselessRoom) {
  synth::SynthOptions so;
  so.frames = 12;
  so.noise = "none";
  const synth::Generator gen(so);
  for (const std::string name : {"icp-p2p-kdtree", "icp-p2l-kdtree", "icp-p2l-lm-rbc-exact", "icp-p2l-rbc-approx",
                                 "icp-photogeo-rbc-approx", "gicp", "nicp"}) {
    TrackerConfig config;
    config.name = name;
    config.landmarks.count = 2048;
    int failures = 0;
    const AteResult ate = computeAte(gen.groundTruth(), trackAll(gen, config, &failures));
    std::printf("%-24s ATE rmse %.5f m, failures %d\n", name.c_str(), ate.error.rmse, failures);
    EXPECT_EQ(failures, 0) << name;
    // 12 frames of slow hand-held motion. Point-to-point pairs two independent random samples of the
    // surfaces, which are never the same points: with 2048 landmarks that bias is ~4 cm here (measured
    // 0.040 m), the planar metrics reach 0.1-0.5 mm.
    const bool point_to_point = name == std::string("icp-p2p-kdtree") || name == std::string("icp-photogeo-rbc-approx");
    EXPECT_LT(ate.error.rmse, point_to_point ? 0.06 : 0.002) << name;
  }
}

TEST(TrackerFactory, EveryListedNameBuilds) {
  for (const auto& name : trackerNames()) {
    TrackerConfig c;
    c.name = name;
    EXPECT_NO_THROW(makeTracker(c, sensorPreset("tum_fr1").camera)) << name;
  }
  TrackerConfig c;
  c.name = "icp-p2l-octree";
  EXPECT_THROW(makeTracker(c, sensorPreset("tum_fr1").camera), Error);
}

// Seed 000 Fig. 1: on a flat, textured wall geometry constrains only three of the six degrees of freedom, so
// geometric ICP slides along the wall while the photogeometric 6-D search (alpha 0.8, Eq. 4) is anchored by
// the poster's colours. No motion prior (the in-plane motion must come from the registration itself) and
// 10 frames per second, so the in-plane motion between frames is ~1 cm. The fixed set is 16x denser than
// the moving one (landmarks.reference_count): otherwise the sampling bias of point-to-point pairs (~1 cm at
// this spacing) hides the difference.
TEST(LandmarkIcpTrackers, PhotogeometricTracksThePosterWhereGeometricIcpSlides) {
  const synth::Generator gen(test::posterWall());
  auto ateOf = [&](const std::string& name) {
    TrackerConfig config;
    config.name = name;
    config.motion_model = MotionModelKind::None;
    config.landmarks.count = 4096;
    config.landmarks.reference_count = 65536;
    const double rmse = computeAte(gen.groundTruth(), trackAll(gen, config)).error.rmse;
    std::printf("poster wall, %-22s ATE rmse %.5f m\n", name.c_str(), rmse);
    return rmse;
  };
  const double photogeometric = ateOf("icp-photogeo-kdtree");
  const double point_to_point = ateOf("icp-p2p-kdtree");
  const double point_to_plane = ateOf("icp-p2l-kdtree");
  // Measured: photogeometric 3.3 mm, point-to-point 13 mm, point-to-plane 46 mm.
  EXPECT_LT(photogeometric, 0.01);
  EXPECT_LT(photogeometric, 0.5 * point_to_point);
  EXPECT_LT(photogeometric, 0.5 * point_to_plane);
}
