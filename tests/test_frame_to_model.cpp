// The TSDF frame-to-model tracker against exact synthetic ground truth.
#include <gtest/gtest.h>

#include <cmath>

#include "rgbdslam/core/error.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/odometry/frame_to_model.h"
#include "rgbdslam/synth/generator.h"
#include "synth_fixture.h"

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
    const TrackingResult r = trackAndCommit(*tracker, f);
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

TEST(FrameToModelTracker, BadMappingOptionsAreAnError) {
  const PinholeCamera camera = synth::Generator(synth::SynthOptions{}).sensor().camera;
  TrackerConfig strides;
  strides.mapping.icp_strides = {3, 0, 1};
  EXPECT_THROW(FrameToModelTracker(strides, camera), Error);
  TrackerConfig scale;
  scale.mapping.raycast_scale = 0.0;
  EXPECT_THROW(FrameToModelTracker(scale, camera), Error);
}

TEST(FrameToModelTracker, BlankFrameFailsAndIsNotIntegrated) {
  const double ate = trackRoom("none", 8, 4);
  EXPECT_LT(ate, 0.005);
}

// The photometric term's Jacobian (projective_icp.h) against central differences of its residual under
// q -> exp(delta) q, on a smooth synthetic intensity image.
TEST(PhotometricTerm, JacobianMatchesNumericDifferentiation) {
  PyramidLevel target;
  target.camera.width = 160;
  target.camera.height = 120;
  target.camera.fx = target.camera.fy = 140.0;
  target.camera.cx = 79.5;
  target.camera.cy = 59.5;
  target.depth = DepthImage(160, 120, 1.0f);
  target.intensity = GreyImage(160, 120);
  for (int v = 0; v < 120; ++v)
    for (int u = 0; u < 160; ++u)
      target.intensity(u, v) = 0.5f + 0.3f * std::sin(0.13f * float(u)) * std::cos(0.09f * float(v) + 0.4f);
  const Eigen::Vector3f points[] = {{0.11f, -0.07f, 1.3f}, {-0.2f, 0.15f, 0.9f}, {0.03f, 0.02f, 2.1f}};
  for (const Eigen::Vector3f& q : points) {
    float r = 0.0f, J[6];
    ASSERT_TRUE(photometricResidual(target, q, 0.4f, r, J));
    for (int i = 0; i < 6; ++i) {
      const double eps = 1e-4;
      Vector6d d = Vector6d::Zero();
      d[i] = eps;
      float rp = 0.0f, rm = 0.0f, unused[6];
      ASSERT_TRUE(photometricResidual(target, (se3::exp(d).cast<float>() * q), 0.4f, rp, unused));
      ASSERT_TRUE(photometricResidual(target, (se3::exp(-d).cast<float>() * q), 0.4f, rm, unused));
      const double numeric = (double(rp) - double(rm)) / (2.0 * eps);
      EXPECT_NEAR(J[i], numeric, 0.02 * std::max(1.0, std::abs(numeric))) << "component " << i;
    }
  }
  // Outside the image or next to a pixel without a model point: no residual.
  float r = 0.0f, J[6];
  EXPECT_FALSE(photometricResidual(target, Eigen::Vector3f(5.0f, 0.0f, 1.0f), 0.4f, r, J));
  target.depth(80, 60) = 0.0f;
  EXPECT_FALSE(photometricResidual(target, Eigen::Vector3f(0.5f / 140.0f, 0.5f / 140.0f, 1.0f), 0.4f, r, J));  // pixel (80, 60)
}

// A flat textured wall (seed 000 Fig. 1's poster): point-to-plane ICP against the model cannot see motion
// along the wall, the photometric term on the model's colour can. No motion prior, 10 frames per second.
TEST(PhotometricTerm, AnchorsFrameToModelTrackingOnThePosterWall) {
  const synth::Generator gen(test::posterWall());
  auto ateOf = [&](float weight) {
    TrackerConfig config;
    config.motion_model = MotionModelKind::None;
    config.mapping.photometric_weight = weight;
    const double rmse = computeAte(gen.groundTruth(), test::trackAll(gen, config)).error.rmse;
    std::printf("poster wall, tsdf, photometric weight %.3f: ATE rmse %.5f m\n", weight, rmse);
    return rmse;
  };
  const double geometric = ateOf(0.0f);
  const double photometric = ateOf(0.05f);
  EXPECT_LT(photometric, 0.01);
  EXPECT_LT(photometric, 0.5 * geometric);
}

TEST(FrameToModelTracker, AFarCandidateIsAlignedAgainstAModelPredictedAtIt) {
  // Recovery verifies a candidate pose with trackFrom. After a fast motion the candidate is far from where the
  // model was last predicted (the last committed frame), and that prediction shows only what the last frame's
  // depth bounded (the depth hint); the tracker predicts the model again at the candidate (mapping.recast_*).
  // Here the last committed frame has no depth in its left half, so its prediction has none there either,
  // while the model holds that part from the frames before.
  synth::SynthOptions so;
  so.trajectory = "fast-rotation";
  so.frames = 16;
  so.noise = "none";
  const synth::Generator gen(so);
  const auto& gt = gen.groundTruth();
  const int last = 4, far = 10;
  ASSERT_GT(so3::angle((gt[far].T_world_cam.inverse() * gt[far + 4].T_world_cam).linear()) * 180 / M_PI, 5.0);
  const double motion_deg = so3::angle((gt[last].T_world_cam.inverse() * gt[far].T_world_cam).linear()) * 180 / M_PI;
  ASSERT_GT(motion_deg, 8.0) << "the test needs a motion beyond mapping.recast_rotation_deg";
  Vector6d nudge;
  nudge << 0.01, -0.005, 0.005, 0.01, -0.015, 0.01;  // a relocaliser's candidate: ~1 deg, ~1 cm off
  const Eigen::Isometry3d candidate = gt[far].T_world_cam * se3::exp(nudge);
  auto verify = [&](const TrackerConfig& config) {
    FrameToModelTracker tracker(config, gen.sensor().camera);
    for (int k = 0; k <= last; ++k) {
      RgbdFrame f = gen.render(k);
      if (k == last)
        for (int v = 0; v < f.depth.height(); ++v)
          for (int u = 0; u < f.depth.width() / 2; ++u) f.depth(u, v) = 0.0f;
      tracker.track(f);
      tracker.commit(std::make_shared<const RgbdFrame>(f), gt[k].T_world_cam, CommitKind::Tracked);
    }
    const RgbdFrame f = gen.render(far);
    tracker.track(f);  // trackFrom refines from the frame track() prepared
    const std::optional<TrackingResult> r = tracker.trackFrom(f, candidate);
    EXPECT_TRUE(r.has_value());
    const bool recasting = config.mapping.recast_rotation_deg > 0.0;
    EXPECT_EQ(tracker.recasts(), recasting ? 1u : 0u);
    if (recasting) {
      // A second candidate near the first uses its prediction; one far from both gets its own; the next frame
      // (after a commit changed the model) predicts again.
      Vector6d small;
      small << 0.0, 0.0, 0.005, 0.0, 0.02, 0.0;
      EXPECT_TRUE(tracker.trackFrom(f, candidate * se3::exp(small)));
      EXPECT_EQ(tracker.recasts(), 1u);
      EXPECT_TRUE(tracker.trackFrom(f, gt[far + 4].T_world_cam));
      EXPECT_EQ(tracker.recasts(), 2u);
      EXPECT_TRUE(tracker.trackFrom(f, candidate));
      EXPECT_EQ(tracker.recasts(), 3u);
      tracker.commit(std::make_shared<const RgbdFrame>(f), gt[far].T_world_cam, CommitKind::Tracked);
      const RgbdFrame next = gen.render(far + 1);
      tracker.track(next);
      EXPECT_TRUE(tracker.trackFrom(next, gt[last].T_world_cam));  // far from the new model pose
      EXPECT_EQ(tracker.recasts(), 4u);
    }
    return r.value_or(TrackingResult{});
  };
  TrackerConfig recast, stale;
  stale.mapping.recast_rotation_deg = 0.0;
  stale.mapping.recast_translation = 0.0;
  const TrackingResult a = verify(recast), b = verify(stale);
  auto err = [&](const TrackingResult& r, double& t, double& deg) {
    const Eigen::Isometry3d d = gt[far].T_world_cam.inverse() * r.T_world_cam;
    t = d.translation().norm(), deg = so3::angle(d.linear()) * 180 / M_PI;
  };
  double ta, da, tb, db;
  err(a, ta, da);
  err(b, tb, db);
  std::printf("far candidate (%.1f deg from the model's pose): re-predicted inliers %.3f, %.4f m / %.3f deg; "
              "stale prediction inliers %.3f, %.4f m / %.3f deg\n",
              motion_deg, a.inlier_ratio, ta, da, b.inlier_ratio, tb, db);
  EXPECT_TRUE(a.tracked) << a.message;
  EXPECT_LT(ta, 0.003);
  EXPECT_LT(da, 0.2);
  EXPECT_GT(a.inlier_ratio, b.inlier_ratio + 0.1);
}
