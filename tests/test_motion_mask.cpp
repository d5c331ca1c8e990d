// Masking of moving objects (seed 003 Sect. III-E) on the synthetic room with a walking box.
#include <gtest/gtest.h>

#include <map>

#include "rgbdslam/core/error.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/odometry/masking_tracker.h"
#include "rgbdslam/odometry/motion_mask.h"
#include "rgbdslam/synth/generator.h"

using namespace rgbdslam;

namespace {

synth::SynthOptions moverOptions(int frames, const std::string& noise, const std::string& scene = "room-mover") {
  synth::SynthOptions so;
  so.scene = scene;
  so.frames = frames;
  so.noise = noise;
  so.seed = 2;
  return so;
}

/// Rendered frames, shared by the tests (rendering dominates their time otherwise).
const std::vector<RgbdFrame>& framesOf(const synth::Generator& gen) {
  static std::map<std::string, std::vector<RgbdFrame>> cache;
  const auto& o = gen.options();
  const std::string key = o.scene + "/" + o.noise + "/" + std::to_string(o.frames) + "/" + std::to_string(o.seed);
  auto& frames = cache[key];
  if (frames.empty())
    for (int k = 0; k < gen.frames(); ++k) frames.push_back(gen.render(k));
  return frames;
}

struct Coverage {
  double mover = 0;   ///< fraction of the mover's pixels masked
  double statics = 0; ///< fraction of the static pixels masked
};

/// Masks frames [first, last] with the exact poses (the masker alone, no tracking) and averages coverage.
Coverage maskCoverage(const synth::Generator& gen, int first, int last) {
  MotionMasker masker(gen.sensor().camera, MotionMaskOptions{});
  double mover = 0, statics = 0;
  int counted = 0;
  for (int k = 0; k <= last; ++k) {
    const RgbdFrame& f = framesOf(gen)[static_cast<std::size_t>(k)];
    const Eigen::Isometry3d& T = gen.groundTruth()[static_cast<std::size_t>(k)].T_world_cam;
    if (k >= first) {
      const Mask mask = masker.compute(f, T).mask;
      const auto labels = gen.movingObjectLabels(k);
      std::size_t n_mover = 0, hit_mover = 0, n_static = 0, hit_static = 0;
      for (std::size_t i = 0; i < labels.size(); ++i) {
        if (!(f.depth[i] > 0)) continue;  // only pixels with a measurement matter to a tracker
        if (labels[i]) ++n_mover, hit_mover += mask[i] != 0;
        else ++n_static, hit_static += mask[i] != 0;
      }
      mover += double(hit_mover) / double(std::max<std::size_t>(n_mover, 1));
      statics += double(hit_static) / double(std::max<std::size_t>(n_static, 1));
      ++counted;
    }
    masker.push(f.depth, T);
  }
  return {mover / counted, statics / counted};
}

/// The default configuration, named: GCC 12 warns falsely (-Wmaybe-uninitialized) on TrackerConfig{} temporaries.
const TrackerConfig& defaultConfig() {
  static const TrackerConfig config;
  return config;
}

Trajectory trackAll(const synth::Generator& gen, bool mask, const TrackerConfig& config = defaultConfig(),
                    MaskingTracker** masking_out = nullptr, std::unique_ptr<Tracker>* keep = nullptr) {
  std::unique_ptr<Tracker> tracker = makeTracker(config, gen.sensor().camera);
  MaskingTracker* masking = nullptr;
  if (mask) {
    auto wrapped = std::make_unique<MaskingTracker>(std::move(tracker), gen.sensor().camera, config.mask);
    masking = wrapped.get();
    tracker = std::move(wrapped);
  }
  Trajectory est;
  for (int k = 0; k < gen.frames(); ++k) {
    const TrackingResult r = trackAndCommit(*tracker, framesOf(gen)[static_cast<std::size_t>(k)]);
    EXPECT_TRUE(r.T_world_cam.matrix().allFinite()) << k;
    est.push_back({gen.timestamp(k), r.T_world_cam});
  }
  if (masking_out) *masking_out = masking;
  if (keep) *keep = std::move(tracker);
  return est;
}

}  // namespace

TEST(MotionMask, FreeSpaceViolationsFlagExactlyWhatMovedInFront) {
  PinholeCamera camera;
  camera.width = 64, camera.height = 48, camera.fx = camera.fy = 50, camera.cx = 31.5, camera.cy = 23.5;
  DepthImage reference(64, 48, 3.0f), current(64, 48, 3.0f);  // a wall at 3 m
  for (int v = 10; v < 30; ++v)
    for (int u = 20; u < 40; ++u) current(u, v) = 2.0f;  // something stepped in front of it
  current(5, 5) = 2.99f;                                    // within the noise: not a violation
  for (int v = 0; v < 48; ++v) reference(60, v) = 0.0f;  // the reference has no depth in one column
  const Mask m = freeSpaceViolations(current, reference, Eigen::Isometry3d::Identity(), camera, MotionMaskOptions{});
  std::size_t wrong = 0;
  for (int v = 0; v < 48; ++v)
    for (int u = 0; u < 64; ++u) {
      const bool inside = u >= 20 && u < 40 && v >= 10 && v < 30;
      wrong += (m(u, v) != 0) != inside;
    }
  EXPECT_EQ(wrong, 0u);
  // The other way round (the object left, the wall reappeared) is not a violation: the wall was hidden.
  EXPECT_EQ(maskCount(freeSpaceViolations(reference, current, Eigen::Isometry3d::Identity(), camera, MotionMaskOptions{})), 0u);
  EXPECT_THROW(freeSpaceViolations(DepthImage(10, 10), reference, Eigen::Isometry3d::Identity(), camera, {}), Error);
}

TEST(MotionMask, KalmanTargetFollowsAConstantVelocityPoint) {
  MotionMaskOptions o;
  TargetTracker tracker(o);
  const Eigen::Vector3d p0(1, 2, 0.8), v(0.6, -0.3, 0);
  for (int k = 0; k < 30; ++k) {
    // A second, static target far away must not disturb the association.
    tracker.update(k / 30.0, {p0 + v * (k / 30.0), Eigen::Vector3d(-2, 0, 1)});
  }
  EXPECT_EQ(tracker.targetCount(), 2);
  TargetSample last;
  for (const auto& s : tracker.history())
    if (s.id == 1) last = s;
  EXPECT_LT((last.position - (p0 + v * (29 / 30.0))).norm(), 1e-3);
  EXPECT_LT((last.velocity - v).norm(), 0.02);
}

TEST(MotionMask, CoversTheMoverAndFewStaticPixels) {
  for (const std::string noise : {"none", "kinect"}) {
    const synth::Generator gen(moverOptions(30, noise));
    const Coverage c = maskCoverage(gen, 12, 24);
    std::printf("%s: mask covers %.1f %% of the mover's pixels and %.2f %% of the static ones (exact poses)\n",
                noise.c_str(), 100 * c.mover, 100 * c.statics);
    EXPECT_GT(c.mover, 0.85) << noise;
    EXPECT_LT(c.statics, 0.04) << noise;  // mostly the dilation ring around the mover
  }
}

TEST(MotionMask, MaskingLowersAteOnTheMovingScene) {
  const synth::Generator gen(moverOptions(30, "kinect"));
  const double plain = computeAte(gen.groundTruth(), trackAll(gen, false)).error.rmse;
  const double masked = computeAte(gen.groundTruth(), trackAll(gen, true)).error.rmse;
  std::printf("room-mover, kinect noise, 30 frames: ATE without masking %.4f m, with masking %.4f m\n", plain, masked);
  EXPECT_LT(masked, 0.5 * plain);
  EXPECT_LT(masked, 0.03);
}

TEST(MotionMask, KalmanPathFollowsTheGroundTruthPath) {
  const synth::Generator gen(moverOptions(30, "none"));
  MaskingTracker* masking = nullptr;
  std::unique_ptr<Tracker> keep;
  trackAll(gen, true, defaultConfig(), &masking, &keep);
  ASSERT_NE(masking, nullptr);
  // The main target: the id with the most samples.
  std::map<int, int> samples;
  for (const auto& s : masking->targets().history()) ++samples[s.id];
  int main_id = 0, most = 0;
  for (const auto& [id, n] : samples)
    if (n > most) main_id = id, most = n;
  const auto& path = gen.movingObjects()[0].path;
  const PinholeCamera& camera = gen.sensor().camera;
  double sum_centre = 0, worst_centre = 0, sum_visible = 0, worst_visible = 0;
  int n = 0;
  for (const auto& s : masking->targets().history()) {
    if (s.id != main_id) continue;
    const int k = static_cast<int>(std::lround((s.timestamp - gen.timestamp(0)) * 30.0));
    const Eigen::Isometry3d& T_world_cam = gen.groundTruth()[static_cast<std::size_t>(k)].T_world_cam;
    // The tracker's world is the first camera frame; the generator's has z up (floor plane x-y).
    const Eigen::Vector3d estimate = gen.groundTruth()[0].T_world_cam * s.position;
    // What the filter measures: the centroid of the box's visible surface (exact labels and depth).
    const auto labels = gen.movingObjectLabels(k);
    const RgbdFrame exact = gen.renderNoiseless(k);
    Eigen::Vector3d visible = Eigen::Vector3d::Zero();
    int pixels = 0;
    for (int v = 0; v < camera.height; ++v)
      for (int u = 0; u < camera.width; ++u)
        if (labels(u, v)) visible += camera.backproject(u, v, exact.depth(u, v)), ++pixels;
    visible = T_world_cam * (visible / pixels);
    const double e_visible = (estimate - visible).norm();
    // The box centre: the visible surface's centroid sits up to half the box's depth in front of it and, when
    // the image border cuts the box, off its middle; its height is that of the visible part. Floor plane only.
    const double e_centre = (estimate - path[static_cast<std::size_t>(k)].T_world_cam.translation()).head<2>().norm();
    sum_visible += e_visible, worst_visible = std::max(worst_visible, e_visible);
    sum_centre += e_centre, worst_centre = std::max(worst_centre, e_centre), ++n;
  }
  std::printf("target %d: %d of %d frames; error to the visible surface's centroid mean %.3f m, max %.3f m; to the "
              "box centre (floor plane) mean %.3f m, max %.3f m; %d targets in all\n",
              main_id, most, gen.frames(), sum_visible / n, worst_visible, sum_centre / n, worst_centre,
              masking->targets().targetCount());
  EXPECT_GE(most, gen.frames() * 3 / 4);
  EXPECT_LT(sum_visible / n, 0.03);
  EXPECT_LT(worst_visible, 0.06);
  EXPECT_LT(sum_centre / n, 0.25);
  EXPECT_LT(worst_centre, 0.35);
}

TEST(MotionMask, StaticRoomIsBarelyMaskedAndNoWorse) {
  const synth::Generator gen(moverOptions(30, "kinect", "room"));
  MaskingTracker* masking = nullptr;
  std::unique_ptr<Tracker> keep;
  const double masked = computeAte(gen.groundTruth(), trackAll(gen, true, defaultConfig(), &masking, &keep)).error.rmse;
  const double plain = computeAte(gen.groundTruth(), trackAll(gen, false)).error.rmse;
  const double fraction = double(masking->maskedPixels()) / (30.0 * 640 * 480);
  std::printf("static room, kinect noise: masked fraction %.3f %%, ATE %.4f m masked vs %.4f m plain\n", 100 * fraction,
              masked, plain);
  EXPECT_LT(fraction, 0.01);
  EXPECT_LT(masked, plain * 1.1 + 0.001);
}
