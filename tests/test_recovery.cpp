// Tracking health, recovery from injected failures (seed 003 Sect. VI-A failsafe) and the Kalman motion prior
// (Sect. VI-A's proposed successor of constant velocity), against exact synthetic ground truth.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <random>

#include "rgbdslam/core/error.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/odometry/kalman_motion.h"
#include "rgbdslam/odometry/motion_model.h"
#include "rgbdslam/odometry/recovery.h"
#include "rgbdslam/odometry/tracking_health.h"
#include "rgbdslam/synth/generator.h"

using namespace rgbdslam;

namespace {

double transErr(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) { return (a.inverse() * b).translation().norm(); }
double rotErrDeg(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return so3::angle((a.inverse() * b).linear()) * 180.0 / M_PI;
}

Eigen::Isometry3d startPose() {
  Vector6d xi;
  xi << 1.0, -0.5, 1.2, 0.3, -0.2, 0.9;
  return se3::exp(xi);
}

}  // namespace

// ---- Kalman motion prior

TEST(KalmanMotion, FollowsAKnownConstantVelocityExactly) {
  Vector6d nu;  // body twist per second
  nu << 0.4, -0.1, 0.25, 0.3, -0.6, 0.45;
  const double dt = 1.0 / 30;
  for (MotionModelKind kind : {MotionModelKind::ConstantVelocity, MotionModelKind::Kalman}) {
    MotionModel model(kind);
    double worst = 0;
    double t = 0;
    for (int k = 0; k < 40; ++k) {
      t += (k == 20 ? 2 : 1) * dt;  // one dropped frame: the prediction spans two intervals
      const Eigen::Isometry3d T = startPose() * se3::exp(nu * t);
      if (k >= 2) worst = std::max(worst, transErr(T, model.predict(t)) + rotErrDeg(T, model.predict(t)) * 1e-3);
      model.update(t, T);
    }
    EXPECT_LT(worst, 1e-9) << toString(kind);
  }
}

TEST(KalmanMotion, NoWorseThanConstantVelocityOnNoisyMeasurements) {
  // Smoothly varying velocity (sinusoidal accelerations ~0.4 m/s^2, ~60 deg/s^2) measured with 5 mm / 0.3 deg
  // noise per frame, like tracked poses. Score: one-step prediction (the tracker's initial guess) and the
  // filtered pose, both against ground truth, RMS over 300 frames.
  const double dt = 1.0 / 30, sigma_t = 0.005, sigma_r = 0.3 * M_PI / 180;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n01(0.0, 1.0);
  Vector6d nu0, amp;
  nu0 << 0.3, 0.0, 0.1, 0.0, 0.4, 0.1;
  amp << 0.2, 0.1, 0.15, 0.4, 0.3, 0.5;
  Eigen::Isometry3d T = startPose();
  std::vector<Eigen::Isometry3d> truth, measured;
  for (int k = 0; k < 300; ++k) {
    truth.push_back(T);
    Vector6d n;
    n << sigma_t * n01(rng), sigma_t * n01(rng), sigma_t * n01(rng), sigma_r * n01(rng), sigma_r * n01(rng),
        sigma_r * n01(rng);
    measured.push_back(T * se3::exp(n));
    const Vector6d nu = nu0 + amp * std::sin(2.0 * k * dt);
    T = T * se3::exp(nu * dt);
  }
  struct Score {
    double pred_t = 0, pred_r = 0, filt_t = 0, filt_r = 0;
  };
  auto run = [&](MotionModelKind kind, const KalmanOptions& ko) {
    MotionModel model(kind, ko);
    Score s;
    int count = 0;
    for (int k = 0; k < 300; ++k) {
      const double t = k * dt;
      if (k >= 10) {  // after the start-up transient of both models
        const Eigen::Isometry3d p = model.predict(t);
        s.pred_t += std::pow(transErr(truth[k], p), 2);
        s.pred_r += std::pow(rotErrDeg(truth[k], p), 2);
      }
      model.update(t, measured[k]);
      if (k >= 10) {
        const Eigen::Isometry3d f = model.predict(t);  // the state at the last stamp
        s.filt_t += std::pow(transErr(truth[k], f), 2);
        s.filt_r += std::pow(rotErrDeg(truth[k], f), 2);
        ++count;
      }
    }
    for (double* v : {&s.pred_t, &s.pred_r, &s.filt_t, &s.filt_r}) *v = std::sqrt(*v / count);
    return s;
  };
  KalmanOptions matched;  // the filter told the true measurement noise
  matched.measurement_sigma_translation = sigma_t;
  matched.measurement_sigma_rotation_deg = sigma_r * 180 / M_PI;
  const Score cv = run(MotionModelKind::ConstantVelocity, {});
  const Score kf = run(MotionModelKind::Kalman, matched);
  const Score kf_default = run(MotionModelKind::Kalman, KalmanOptions{});
  std::printf("one-step prediction RMS: constant velocity %.2f mm %.3f deg; Kalman %.2f mm %.3f deg "
              "(default options %.2f mm %.3f deg)\n",
              cv.pred_t * 1e3, cv.pred_r, kf.pred_t * 1e3, kf.pred_r, kf_default.pred_t * 1e3, kf_default.pred_r);
  std::printf("filtered pose RMS: measurements %.2f mm %.3f deg; Kalman %.2f mm %.3f deg\n", cv.filt_t * 1e3,
              cv.filt_r, kf.filt_t * 1e3, kf.filt_r);
  EXPECT_LT(kf.pred_t, cv.pred_t);
  EXPECT_LT(kf.pred_r, cv.pred_r);
  EXPECT_LT(kf_default.pred_t, cv.pred_t);
  EXPECT_LT(kf_default.pred_r, cv.pred_r);
  EXPECT_LT(kf.filt_t, cv.filt_t);  // the filtered pose beats the raw measurement
  EXPECT_LT(kf.filt_r, cv.filt_r);
}

TEST(MotionModel, RelocaliseKeepsTheVelocityFromBeforeTheFailure) {
  Vector6d nu;
  nu << 0.3, 0.0, -0.2, 0.1, 0.5, 0.0;
  const double dt = 1.0 / 30;
  auto truth = [&](int k) { return startPose() * se3::exp(nu * (k * dt)); };
  for (MotionModelKind kind : {MotionModelKind::ConstantVelocity, MotionModelKind::Kalman}) {
    MotionModel model(kind);
    for (int k = 0; k < 5; ++k) model.update(k * dt, truth(k));
    Vector6d junk;
    junk << 1, 2, 3, 0.5, 0.5, 0.5;
    model.update(5 * dt, se3::exp(junk));  // a failed frame's wrong pose
    model.relocalise(5 * dt, truth(5));   // recovered
    EXPECT_LT(transErr(truth(6), model.predict(6 * dt)), 1e-9) << toString(kind);
    EXPECT_LT(rotErrDeg(truth(6), model.predict(6 * dt)), 1e-7) << toString(kind);
  }
  EXPECT_EQ(parseMotionModel("kalman"), MotionModelKind::Kalman);
  EXPECT_EQ(toString(MotionModelKind::Kalman), "kalman");
  EXPECT_THROW(parseMotionModel("ekf"), Error);
  KalmanOptions bad;
  bad.acceleration_sigma = 0;
  EXPECT_THROW(PoseVelocityKalman{bad}, Error);
}

// ---- Health check

TEST(TrackingHealth, FlagsEachFailureKind) {
  TrackingResult good;
  good.inlier_ratio = 0.8;
  good.rmse = 0.005;
  good.information = 1e6 * Matrix6d::Identity();
  const Eigen::Isometry3d predicted = Eigen::Isometry3d::Identity();
  const HealthOptions o;
  const double dt = 1.0 / 30;
  EXPECT_TRUE(checkTrackingHealth(good, &predicted, dt, o).healthy);

  TrackingResult r = good;
  r.inlier_ratio = 0.05;
  EXPECT_NE(checkTrackingHealth(r, &predicted, dt, o).reason.find("inlier ratio"), std::string::npos);
  r = good;
  r.rmse = 0.2;
  EXPECT_NE(checkTrackingHealth(r, &predicted, dt, o).reason.find("residual"), std::string::npos);
  r = good;
  r.information(0, 0) = 1.0;  // translation along x constrained to 1 m only: a corridor
  HealthReport h = checkTrackingHealth(r, &predicted, dt, o);
  EXPECT_NE(h.reason.find("degenerate"), std::string::npos);
  EXPECT_NEAR(h.translation_std, 1.0, 1e-9);
  r = good;
  r.information.row(5).setZero();
  r.information.col(5).setZero();  // rank deficient
  EXPECT_NE(checkTrackingHealth(r, &predicted, dt, o).reason.find("degenerate"), std::string::npos);
  r = good;
  r.T_world_cam.translation() << 0.2, 0, 0;  // 20 cm off the prediction in one frame: 6 m/s
  h = checkTrackingHealth(r, &predicted, dt, o);
  EXPECT_NE(h.reason.find("velocity jump"), std::string::npos);
  EXPECT_NEAR(h.velocity_change, 6.0, 1e-9);
  EXPECT_TRUE(checkTrackingHealth(r, &predicted, 10 * dt, o).healthy);  // the same after a 10-frame gap is fine
  EXPECT_TRUE(checkTrackingHealth(r, nullptr, dt, o).healthy);         // no prediction: no jump check
  r = good;
  r.T_world_cam.linear() = so3::exp(Eigen::Vector3d(0, 0.3, 0));  // 17 deg in a frame
  EXPECT_NE(checkTrackingHealth(r, &predicted, dt, o).reason.find("angular"), std::string::npos);
  r = good;
  r.tracked = false;
  r.message = "ICP: too few inliers";
  EXPECT_EQ(checkTrackingHealth(r, &predicted, dt, o).reason, "ICP: too few inliers");
  r = good;
  r.information.setZero();  // not provided: no degeneracy check
  EXPECT_TRUE(checkTrackingHealth(r, &predicted, dt, o).healthy);
}

// ---- Recovery on a synthetic run with injected failures

namespace {

/// One frame of the injected sequence: which generator frame, at which stamp, whether blanked.
struct Shot {
  int k;
  double stamp;
  bool blank = false;
  bool no_colour = false;
};

/// 30 frames of the room on the fast-rotation path (Kinect noise): frames 0-7, then 3 frames dropped (the
/// stamps skip too), a blank frame (all-zero depth) at k = 13, then after k = 17 a jump: the camera skips 10
/// frames of its path (~30 deg) while the stamps continue at 30 Hz (a lost stretch of the stream, or a
/// kidnapped camera).
constexpr int kJumpAfter = 17, kJumpFrames = 10;
std::vector<Shot> injectedSequence(const synth::Generator& gen) {
  std::vector<Shot> shots;
  int k = 0;
  double stamp = gen.timestamp(0);
  for (int i = 0; i < 30; ++i) {
    Shot s{k, stamp};
    if (k == 13) s.blank = true;
    shots.push_back(s);
    int next = k + 1;
    if (k == 7) next = k + 4;  // dropped frames
    if (k == kJumpAfter) next = k + 1 + kJumpFrames;
    stamp = (k == kJumpAfter) ? stamp + 1.0 / 30 : stamp + (next - k) / 30.0;
    k = next;
  }
  return shots;
}

struct RunOutcome {
  Trajectory estimate, truth;
  int failures = 0, recovered = 0;
  std::vector<int> recovered_at;
  std::vector<double> unconfirmed_translation, unconfirmed_rotation;  ///< per frame (TrackingResult::unconfirmed)
  bool all_finite = true;
};

/// Renders are the slow part of these tests: each generator frame is rendered once per process (all tests here
/// use the same generator options).
const RgbdFrame& cachedRender(const synth::Generator& gen, int k) {
  static std::map<int, RgbdFrame> cache;
  auto it = cache.find(k);
  if (it == cache.end()) it = cache.emplace(k, gen.render(k)).first;
  return it->second;
}

RunOutcome runInjected(Tracker& tracker, const synth::Generator& gen, const std::vector<Shot>& shots) {
  RunOutcome out;
  for (std::size_t i = 0; i < shots.size(); ++i) {
    RgbdFrame f = cachedRender(gen, shots[i].k);
    f.timestamp = shots[i].stamp;
    if (shots[i].blank) f.depth.fill(0.0f);
    if (shots[i].no_colour) f.colour.fill(Rgb8{128, 128, 128});
    const TrackingResult r = trackAndCommit(tracker, f);
    out.all_finite = out.all_finite && se3::isValid(r.T_world_cam, 1e-6);
    if (!r.tracked) ++out.failures;
    if (r.recovered) {
      ++out.recovered;
      out.recovered_at.push_back(int(i));
    }
    out.unconfirmed_translation.push_back(r.unconfirmed.translation);
    out.unconfirmed_rotation.push_back(r.unconfirmed.rotation);
    out.estimate.push_back({shots[i].stamp, r.T_world_cam});
    out.truth.push_back({shots[i].stamp, gen.groundTruth()[shots[i].k].T_world_cam});
  }
  return out;
}

synth::Generator injectedGenerator() {
  synth::SynthOptions so;
  so.frames = 45;
  so.trajectory = "fast-rotation";
  so.noise = "kinect";
  so.seed = 2;
  return synth::Generator(so);
}

}  // namespace

TEST(Recovery, InjectedFailuresFinishWithBoundedError) {
  const synth::Generator gen = injectedGenerator();
  const auto shots = injectedSequence(gen);
  const Eigen::Isometry3d jump = gen.groundTruth()[kJumpAfter].T_world_cam.inverse() * gen.groundTruth()[kJumpAfter + 1 + kJumpFrames].T_world_cam;
  std::printf("injected jump: %.3f m, %.2f deg between consecutive stamps\n", jump.translation().norm(),
              so3::angle(jump.linear()) * 180 / M_PI);
  TrackerConfig config;  // icp-p2l-projective, recovery enabled by default
  auto plain = makeTracker(config, gen.sensor().camera);
  const RunOutcome without = runInjected(*plain, gen, shots);
  auto wrapped = withRecovery(makeTracker(config, gen.sensor().camera), config, gen.sensor().camera);
  const RunOutcome with = runInjected(*wrapped, gen, shots);
  ASSERT_EQ(with.estimate.size(), shots.size());
  EXPECT_TRUE(with.all_finite);
  EXPECT_TRUE(without.all_finite);
  const AteResult ate_with = computeAte(with.truth, with.estimate);
  const AteResult ate_without = computeAte(without.truth, without.estimate);
  std::printf("injected failures: with recovery ATE rmse %.4f m (max %.4f), %d failed, %d recovered (at",
              ate_with.error.rmse, ate_with.error.max, with.failures, with.recovered);
  for (int i : with.recovered_at) std::printf(" %d", i);
  std::printf("); without recovery ATE rmse %.4f m (max %.4f), %d failed\n", ate_without.error.rmse,
              ate_without.error.max, without.failures);
  EXPECT_EQ(ate_with.pairs, shots.size());
  EXPECT_LT(ate_with.error.rmse, 0.02);  // the stated bound: 2 cm RMS over the 30 frames
  EXPECT_LT(ate_with.error.max, 0.04);
  EXPECT_GT(ate_without.error.rmse, 3.0 * ate_with.error.rmse);
  EXPECT_GE(with.recovered, 1);
  // The blank frame cannot be recovered (no depth): it is a failure with the predicted pose.
  EXPECT_GE(with.failures, 1);
}

namespace {

/// The short hand-held walk through the room (Kinect noise) of the doubt tests.
synth::Generator handheldGenerator(int frames) {
  synth::SynthOptions so;
  so.frames = frames;
  so.trajectory = "handheld";
  so.noise = "kinect";
  so.seed = 3;
  return synth::Generator(so);
}

/// A relocaliser that proposes a fixed pose (for the plug-in test: the hypothesis grid goes here).
class FixedRelocaliser final : public Relocaliser {
 public:
  FixedRelocaliser(std::string name, const Eigen::Isometry3d& T) : name_(std::move(name)), T_(T) {}
  std::string name() const override { return name_; }
  std::optional<Eigen::Isometry3d> relocalise(const RgbdFrame&, const RgbdFrame&, const Eigen::Isometry3d&,
                                              const Eigen::Isometry3d&) override {
    ++calls;
    return T_;
  }
  int calls = 0;

 private:
  std::string name_;
  Eigen::Isometry3d T_;
};

}  // namespace

TEST(Recovery, AddedRelocalisersAreVerifiedBeforeUse) {
  // The jump frame has no texture (grey colour): features cannot recover it, an added relocaliser can. A wrong
  // candidate (1 m off) is rejected by the verifying ICP; the right one (close to the truth) is accepted.
  const synth::Generator gen = injectedGenerator();
  auto shots = injectedSequence(gen);
  std::size_t jump_index = 0;
  for (std::size_t i = 1; i < shots.size(); ++i)
    if (shots[i].k - shots[i - 1].k > 5) jump_index = i;
  shots[jump_index].no_colour = true;
  const Eigen::Isometry3d T_world_cam0 = gen.groundTruth()[0].T_world_cam;
  const Eigen::Isometry3d truth = T_world_cam0.inverse() * gen.groundTruth()[shots[jump_index].k].T_world_cam;
  Eigen::Isometry3d wrong = truth, close = truth;
  wrong.translation() += Eigen::Vector3d(1.0, 0, 0);
  Vector6d nudge;
  nudge << 0.01, -0.01, 0.005, 0.005, -0.005, 0.003;
  close = close * se3::exp(nudge);

  const std::vector<Shot> head(shots.begin(), shots.begin() + jump_index + 1);
  const auto run = [&](double confirm_translation, double confirm_rotation_deg) {
    TrackerConfig config;
    config.robust.recovery.confirm_translation = confirm_translation;
    config.robust.recovery.confirm_rotation_deg = confirm_rotation_deg;
    RecoveringTracker tracker(makeTracker(config, gen.sensor().camera), config, gen.sensor().camera);
    auto liar = std::make_unique<FixedRelocaliser>("liar", wrong);
    auto oracle = std::make_unique<FixedRelocaliser>("oracle", close);
    FixedRelocaliser* liar_ptr = liar.get();
    tracker.addRelocaliser(std::move(liar));
    tracker.addRelocaliser(std::move(oracle));
    RunOutcome out = runInjected(tracker, gen, head);
    EXPECT_GE(liar_ptr->calls, 1);
    return out;
  };
  const RunOutcome out = run(RecoveryOptions{}.confirm_translation, RecoveryOptions{}.confirm_rotation_deg);
  ASSERT_FALSE(out.recovered_at.empty());
  EXPECT_EQ(std::size_t(out.recovered_at.back()), jump_index);
  EXPECT_LT(transErr(truth, out.estimate.back().T_world_cam), 0.02);
  // The estimate failed the health check ("velocity jump"); the grid's and the oracle's verified candidates agree,
  // so the recovery is confirmed and reports nothing (nor does any frame only doubted, as the earlier ones).
  for (std::size_t i = 0; i < head.size(); ++i) {
    EXPECT_EQ(out.unconfirmed_translation[i], 0.0) << i;
    EXPECT_EQ(out.unconfirmed_rotation[i], 0.0) << i;
  }
  // With the confirmation off nothing can confirm it: the same recovered pose, now reported unconfirmed with its
  // distance from the motion prior (which predicted the rotation going on, not the jump).
  const RunOutcome unconfirmed = run(0.0, 0.0);
  ASSERT_FALSE(unconfirmed.recovered_at.empty());
  EXPECT_EQ(std::size_t(unconfirmed.recovered_at.back()), jump_index);
  EXPECT_LT(transErr(truth, unconfirmed.estimate.back().T_world_cam), 0.02);
  std::printf("unconfirmed recovery: %.4f m, %.2f deg from the prior\n", unconfirmed.unconfirmed_translation.back(),
              unconfirmed.unconfirmed_rotation.back() * 180 / M_PI);
  EXPECT_GT(unconfirmed.unconfirmed_rotation.back(), 10.0 * M_PI / 180);  // measured 0.009 m, 34.6 deg
  EXPECT_TRUE(std::isfinite(unconfirmed.unconfirmed_translation.back()));
  for (std::size_t i = 0; i + 1 < head.size(); ++i) EXPECT_EQ(unconfirmed.unconfirmed_translation[i], 0.0) << i;
}

// A frame-to-frame tracker's doubted estimate is verified by the same alignment as every candidate; confirmed
// (moved by no more than a candidate may be), it stands as it is and no relocaliser runs. Every estimate is
// doubted here (a zero-width motion-prior test) on the frames before the injected jump.
TEST(Recovery, ConfirmedDoubtOfAFrameToFrameTrackerKeepsItsEstimate) {
  const synth::Generator gen = handheldGenerator(12);
  std::vector<Shot> head;
  for (int k = 0; k < 12; ++k) head.push_back({k, gen.timestamp(k)});
  TrackerConfig config;
  config.name = "icp-p2l-projective";
  config.robust.recovery.doubt_rotation_deg = 1e-9;
  config.robust.recovery.doubt_translation = 1e-12;
  RecoveringTracker tracker(makeTracker(config, gen.sensor().camera), config, gen.sensor().camera);
  ASSERT_FALSE(tracker.estimatesOnly());
  auto liar = std::make_unique<FixedRelocaliser>("liar", Eigen::Isometry3d::Identity());
  FixedRelocaliser* liar_ptr = liar.get();
  tracker.addRelocaliser(std::move(liar));
  // Rendered here, not through cachedRender(), whose cache holds the fast-rotation generator's frames.
  std::vector<RgbdFrame> frames;
  for (const Shot& shot : head) {
    frames.push_back(gen.render(shot.k));
    frames.back().timestamp = shot.stamp;
  }
  auto plain = makeTracker(config, gen.sensor().camera);
  int recovered = 0, failures = 0;
  for (const RgbdFrame& f : frames) {
    const TrackingResult d = trackAndCommit(tracker, f);
    const TrackingResult a = trackAndCommit(*plain, f);
    recovered += d.recovered;
    failures += !d.tracked;
    EXPECT_TRUE(d.T_world_cam.isApprox(a.T_world_cam, 1e-12)) << f.timestamp;  // the tracker's own estimate
  }
  EXPECT_EQ(recovered, 0);
  EXPECT_EQ(failures, 0);
  EXPECT_EQ(liar_ptr->calls, 0);
}

// A doubted frame's search stops once two independent starts agree: the features' verified candidate lands on
// the doubted estimate (the tsdf tracker on a textured room, every estimate doubted by a zero-width prior test),
// so the relocalisers after it -- here one added at the end -- never run; with the confirmation off they run on
// every doubted frame. Either way the poses stay on the truth.
TEST(Recovery, AgreeingStartsSkipTheLaterRelocalisers) {
  const synth::Generator gen = handheldGenerator(6);
  std::vector<RgbdFrame> frames;
  for (int k = 0; k < 6; ++k) frames.push_back(gen.render(k));
  auto run = [&](double confirm_translation, double confirm_rotation_deg) {
    TrackerConfig config;  // tsdf
    config.robust.recovery.doubt_rotation_deg = 1e-9;  // every frame doubted: with a prior, by its distance,
    config.robust.recovery.doubt_translation = 1e-12;
    config.robust.recovery.doubt_motion_rotation_deg = 1e-9;  // and the second frame (no prior) by its motion
    config.robust.recovery.doubt_motion_translation = 1e-12;
    config.robust.recovery.confirm_translation = confirm_translation;
    config.robust.recovery.confirm_rotation_deg = confirm_rotation_deg;
    RecoveringTracker tracker(makeTracker(config, gen.sensor().camera), config, gen.sensor().camera);
    EXPECT_TRUE(tracker.estimatesOnly());
    auto late = std::make_unique<FixedRelocaliser>("late", Eigen::Isometry3d::Identity());
    FixedRelocaliser* late_ptr = late.get();
    tracker.addRelocaliser(std::move(late));
    double worst = 0;
    const Eigen::Isometry3d T_cam0_world = gen.groundTruth()[0].T_world_cam.inverse();
    for (std::size_t k = 0; k < frames.size(); ++k) {
      const TrackingResult r = trackAndCommit(tracker, frames[k]);
      EXPECT_TRUE(r.tracked) << k;
      EXPECT_EQ(r.unconfirmed.translation, 0.0) << k;  // doubted, not unhealthy: nothing to report
      EXPECT_EQ(r.unconfirmed.rotation, 0.0) << k;
      worst = std::max(worst, transErr(T_cam0_world * gen.groundTruth()[k].T_world_cam, r.T_world_cam));
    }
    EXPECT_LT(worst, 0.01);
    return late_ptr->calls;
  };
  EXPECT_EQ(run(0.02, 1.0), 0);
  EXPECT_EQ(run(0.0, 0.0), int(frames.size()) - 1);
}

namespace {

/// The hand-held walk's first five frames and how far the camera moves between the first two (m).
struct FiveFrames {
  synth::Generator gen = handheldGenerator(5);
  std::vector<RgbdFrame> frames;
  double step_t = 0;
  FiveFrames() {
    for (int k = 0; k < 5; ++k) frames.push_back(gen.render(k));
    double step_deg = 0;
    se3::beyond(gen.groundTruth()[0].T_world_cam.inverse() * gen.groundTruth()[1].T_world_cam, 0, 0, &step_t, &step_deg);
  }
};

}  // namespace

// Before a motion has been measured the prior is the last pose, so an estimate's distance from it is the frame's own
// motion: the second frame is doubted only beyond the fast-motion bounds (doubt_motion_*), the later ones by their
// distance from the prediction (doubt_*).
TEST(Recovery, TheSecondFrameIsDoubtedOnlyAsFastMotion) {
  const FiveFrames five;
  const synth::Generator& gen = five.gen;
  const std::vector<RgbdFrame>& frames = five.frames;
  const double step_t = five.step_t;
  ASSERT_GT(step_t, 1e-3);  // the camera moves between the first two frames
  auto relocaliserCalls = [&](double doubt_motion_translation) {
    TrackerConfig config;  // tsdf
    config.robust.recovery.doubt_rotation_deg = 1e-9;  // any distance from a predicted motion is doubted
    config.robust.recovery.doubt_translation = 1e-12;
    config.robust.recovery.doubt_motion_translation = doubt_motion_translation;
    config.robust.recovery.doubt_motion_rotation_deg = 0.0;  // not by rotation
    config.robust.recovery.confirm_translation = 0.0;        // every relocaliser runs on a doubted frame
    config.robust.recovery.confirm_rotation_deg = 0.0;
    RecoveringTracker tracker(makeTracker(config, gen.sensor().camera), config, gen.sensor().camera);
    auto probe = std::make_unique<FixedRelocaliser>("probe", Eigen::Isometry3d::Identity());
    FixedRelocaliser* probe_ptr = probe.get();
    tracker.addRelocaliser(std::move(probe));
    std::vector<int> calls;
    for (const RgbdFrame& frame : frames) {
      EXPECT_TRUE(trackAndCommit(tracker, frame).tracked);
      calls.push_back(probe_ptr->calls);
    }
    return calls;
  };
  // The first frame's motion within the fast-motion bound: not doubted; every later frame is.
  EXPECT_EQ(relocaliserCalls(2.0 * step_t), (std::vector<int>{0, 0, 1, 2, 3}));
  // Beyond it: doubted too.
  EXPECT_EQ(relocaliserCalls(0.5 * step_t), (std::vector<int>{0, 1, 2, 3, 4}));
}

namespace {

/// A relocaliser with a preparation step (as the features' and the grid's), counting when it is prepared ahead.
class PreparingRelocaliser final : public Relocaliser {
 public:
  std::string name() const override { return "preparing"; }
  std::optional<Eigen::Isometry3d> relocalise(const RgbdFrame&, const RgbdFrame&, const Eigen::Isometry3d&,
                                              const Eigen::Isometry3d&) override {
    ++calls;
    return std::nullopt;
  }
  void prepare(const RgbdFrame& frame, const RgbdFrame&) override { prepared_stamps.push_back(frame.timestamp); }
  int preparationsPending(const RgbdFrame&, const RgbdFrame&) const override { return 1; }
  int calls = 0;
  std::vector<double> prepared_stamps;
};

}  // namespace

// A relocaliser after the first is prepared ahead of the search (beside the verification of "no motion") only
// when the last frame's search ran it: on a run of frames that need it, not on the first searched frame after
// accepted ones, and not when agreeing starts made it "not needed" (the grid on tum_fr3_cabinet_kf58).
TEST(Recovery, LaterRelocalisersArePreparedAheadOnlyAfterASearchThatRanThem) {
  const FiveFrames five;
  const synth::Generator& gen = five.gen;
  const std::vector<RgbdFrame>& frames = five.frames;
  const double step_t = five.step_t;
  auto run = [&](double confirm_translation, double confirm_rotation_deg) {
    TrackerConfig config;  // tsdf
    config.robust.recovery.doubt_rotation_deg = 1e-9;  // frames 2.. doubted (a predicted motion)
    config.robust.recovery.doubt_translation = 1e-12;
    config.robust.recovery.doubt_motion_translation = 2.0 * step_t;  // the second frame not: it is not searched
    config.robust.recovery.doubt_motion_rotation_deg = 0.0;
    config.robust.recovery.confirm_translation = confirm_translation;
    config.robust.recovery.confirm_rotation_deg = confirm_rotation_deg;
    RecoveringTracker tracker(makeTracker(config, gen.sensor().camera), config, gen.sensor().camera);
    auto probe = std::make_unique<PreparingRelocaliser>();
    PreparingRelocaliser* probe_ptr = probe.get();
    tracker.addRelocaliser(std::move(probe));
    std::vector<int> searched;
    for (const RgbdFrame& frame : frames) {
      EXPECT_TRUE(trackAndCommit(tracker, frame).tracked);
      searched.push_back(probe_ptr->calls);
    }
    return std::pair{searched, probe_ptr->prepared_stamps};
  };
  // Every relocaliser runs: searched on frames 2, 3, 4; prepared ahead on 3 and 4.
  const auto [searched, prepared] = run(0.0, 0.0);
  EXPECT_EQ(searched, (std::vector<int>{0, 0, 1, 2, 3}));
  EXPECT_EQ(prepared, (std::vector<double>{frames[3].timestamp, frames[4].timestamp}));
  // Agreeing starts before it: never run, never prepared ahead.
  const auto [searched_confirmed, prepared_confirmed] = run(0.02, 1.0);
  EXPECT_EQ(searched_confirmed, (std::vector<int>{0, 0, 0, 0, 0}));
  EXPECT_TRUE(prepared_confirmed.empty());
}

// "No motion since the keyframe" is bounded like every candidate: on the fast-rotation path at every 3rd frame
// (5-9 deg between frames, all doubted) its alignment must move it beyond max_refinement_rotation_deg, and is then
// turned down, never the winner (left free it slid into wrong basins on fr1/rpy at every 8th frame).
TEST(Recovery, NoMotionIsBoundedLikeTheOtherCandidates) {
  const synth::Generator gen = injectedGenerator();
  TrackerConfig config;  // tsdf
  config.robust.recovery.doubt_rotation_deg = 1e-9;  // every frame searched
  config.robust.recovery.doubt_translation = 1e-12;
  config.robust.recovery.doubt_motion_rotation_deg = 1e-9;
  config.robust.recovery.doubt_motion_translation = 1e-12;
  config.robust.recovery.confirm_translation = 0.0;  // every candidate verified
  config.robust.recovery.confirm_rotation_deg = 0.0;
  RecoveringTracker tracker(makeTracker(config, gen.sensor().camera), config, gen.sensor().camera);
  int bounded = 0;
  for (int k = 0; k <= 12; k += 3) {
    const TrackingResult r = trackAndCommit(tracker, cachedRender(gen, k));
    EXPECT_TRUE(r.tracked) << k;
    EXPECT_EQ(r.message.find("recovered by no-motion"), std::string::npos) << k << ": " << r.message;
    bounded += r.message.find("no-motion: verifying alignment moved the candidate by") != std::string::npos;
  }
  EXPECT_GE(bounded, 2);
}

// The choice between verified results: the most inliers, unless the other is a much tighter alignment with nearly
// as many inliers (the numbers of fr1/rpy at every 6th frame, third frame: a wrong basin 0.532 / 24.6 mm against
// the features' right pose 0.528 / 3.5 mm).
TEST(Recovery, AMuchTighterAlignmentWinsOverSlightlyMoreInliers) {
  RecoveryOptions o;
  auto result = [](double inliers, double rmse) {
    TrackingResult r;
    r.inlier_ratio = inliers;
    r.rmse = rmse;
    return r;
  };
  const TrackingResult wrong_basin = result(0.532, 0.0246), right = result(0.528, 0.0035);
  EXPECT_TRUE(betterRecoveryResult(right, wrong_basin, o));
  EXPECT_FALSE(betterRecoveryResult(wrong_basin, right, o));
  // Otherwise the inliers decide: similar fits, or a tighter one with too few inliers.
  EXPECT_TRUE(betterRecoveryResult(result(0.73, 0.0160), result(0.72, 0.0158), o));
  EXPECT_FALSE(betterRecoveryResult(result(0.72, 0.0158), result(0.73, 0.0160), o));
  EXPECT_FALSE(betterRecoveryResult(result(0.40, 0.0030), result(0.60, 0.0200), o));
  EXPECT_TRUE(betterRecoveryResult(result(0.60, 0.0200), result(0.40, 0.0030), o));
  // The bounds themselves: rmse exactly half, inliers exactly 0.9 of the other's.
  EXPECT_TRUE(betterRecoveryResult(result(0.45, 0.010), result(0.50, 0.020), o));
  EXPECT_FALSE(betterRecoveryResult(result(0.44, 0.010), result(0.50, 0.020), o));
  EXPECT_FALSE(betterRecoveryResult(result(0.49, 0.0101), result(0.50, 0.020), o));
  // A still tighter fit needs fewer of the other's inliers: 0.9 at 2x, 0.8 at 4x (log scale). fr1/rpy at every
  // 8th frame, third frame: the features' right pose 0.455 / 4.7 mm against a wrong basin's 0.534 / 24.5 mm (5.2x:
  // 0.76 needed, 0.85 there); with a flat 0.9 the wrong basin stood and the run ended at ATE 0.18 m.
  EXPECT_TRUE(betterRecoveryResult(result(0.455, 0.0047), result(0.534, 0.0245), o));
  EXPECT_TRUE(betterRecoveryResult(result(0.40, 0.005), result(0.50, 0.020), o));
  EXPECT_FALSE(betterRecoveryResult(result(0.39, 0.005), result(0.50, 0.020), o));
  // Off: inliers alone.
  o.tighter_rmse_factor = 0.0;
  EXPECT_FALSE(betterRecoveryResult(right, wrong_basin, o));
  EXPECT_TRUE(betterRecoveryResult(wrong_basin, right, o));
}

TEST(MotionModel, PredictsMotionOnceTwoPosesAreKnown) {
  const Eigen::Isometry3d a = startPose(), b = startPose() * se3::exp((Vector6d() << 0.01, 0, 0, 0, 0.02, 0).finished());
  MotionModel model(MotionModelKind::ConstantVelocity), none(MotionModelKind::None), kalman(MotionModelKind::Kalman);
  for (MotionModel* m : {&model, &none, &kalman}) {
    EXPECT_FALSE(m->predictsMotion());
    m->update(0.0, a);
    EXPECT_FALSE(m->predictsMotion());
    m->update(1.0 / 30, b);
  }
  EXPECT_TRUE(model.predictsMotion());
  EXPECT_TRUE(kalman.predictsMotion());
  EXPECT_FALSE(none.predictsMotion());  // its prediction is always the last pose
  MotionModel fresh;
  fresh.update(0.0, a);
  fresh.relocalise(1.0 / 30, b);  // re-anchored with no motion to keep
  EXPECT_FALSE(fresh.predictsMotion());
}

TEST(MotionModel, CorrectReplacesTheLastSampleAndMeasuresTheVelocityFromIt) {
  Vector6d nu;
  nu << 0.2, 0.1, -0.1, 0.2, -0.3, 0.1;
  const double dt = 1.0 / 30;
  auto truth = [&](int k) { return startPose() * se3::exp(nu * (k * dt)); };
  MotionModel model(MotionModelKind::ConstantVelocity);
  for (int k = 0; k < 4; ++k) model.update(k * dt, truth(k));
  Vector6d off;
  off << 0.02, 0, 0, 0, 0.05, 0;
  model.update(4 * dt, truth(4) * se3::exp(off));  // a slightly wrong estimate of frame 4
  model.correct(4 * dt, truth(4));                  // the recovery's pose for it
  EXPECT_LT(transErr(truth(5), model.predict(5 * dt)), 1e-9);
  EXPECT_LT(rotErrDeg(truth(5), model.predict(5 * dt)), 1e-7);
  // Against a velocity that changed at frame 4, correct() follows the new motion, relocalise() the old one.
  Vector6d nu2 = 2.0 * nu;
  auto bent = [&](int k) { return k <= 3 ? truth(k) : truth(3) * se3::exp(nu2 * ((k - 3) * dt)); };
  MotionModel corrected, relocalised;
  for (int k = 0; k < 4; ++k) {
    corrected.update(k * dt, bent(k));
    relocalised.update(k * dt, bent(k));
  }
  corrected.update(4 * dt, bent(4) * se3::exp(off));
  relocalised.update(4 * dt, bent(4) * se3::exp(off));
  corrected.correct(4 * dt, bent(4));
  relocalised.relocalise(4 * dt, bent(4));
  EXPECT_LT(transErr(bent(5), corrected.predict(5 * dt)), 1e-9);
  EXPECT_GT(transErr(bent(5), relocalised.predict(5 * dt)), 1e-3);
  // No sample at that stamp: the same as relocalise().
  MotionModel a, b;
  for (int k = 0; k < 4; ++k) {
    a.update(k * dt, truth(k));
    b.update(k * dt, truth(k));
  }
  a.correct(5 * dt, truth(5));
  b.relocalise(5 * dt, truth(5));
  EXPECT_TRUE(a.predict(6 * dt).isApprox(b.predict(6 * dt), 1e-12));
}

TEST(Recovery, DisabledMeansTheTrackerItself) {
  TrackerConfig config;
  const PinholeCamera camera = synth::Generator(synth::SynthOptions{}).sensor().camera;
  config.robust.recovery.enabled = false;
  auto inner = makeTracker(config, camera);
  Tracker* raw = inner.get();
  EXPECT_EQ(withRecovery(std::move(inner), config, camera).get(), raw);
  config.robust.recovery.widening = 0.5;
  config.robust.recovery.enabled = true;
  EXPECT_THROW(RecoveringTracker(makeTracker(config, camera), config, camera), Error);
  const TrackerConfig defaults;  // named: GCC 12 warns falsely (-Wmaybe-uninitialized) on a TrackerConfig{} temporary
  EXPECT_THROW(RecoveringTracker(nullptr, defaults, camera), Error);
}

// The grid relocaliser needs depth only: from a keyframe 8 frames back on the fast rotation (~25 deg away, far
// outside what the ICP gates accept from the prediction), with the colour blanked so that features find
// nothing, it proposes a pose the verifying ICP can accept (within the 5 cm / 3 deg refinement bound).
TEST(Recovery, GridRelocaliserFindsALargeMotionFromDepthAlone) {
  synth::SynthOptions so;
  so.trajectory = "fast-rotation";
  so.frames = 20;
  so.noise = "none";
  const synth::Generator gen(so);
  TrackerConfig config;
  GridRelocaliser grid(config, gen.sensor().camera);
  RgbdFrame keyframe = gen.render(4), frame = gen.render(12);
  keyframe.colour.fill(Rgb8{0, 0, 0});
  frame.colour.fill(Rgb8{0, 0, 0});
  const Eigen::Isometry3d T_world_kf = gen.groundTruth()[4].T_world_cam, truth = gen.groundTruth()[12].T_world_cam;
  const double motion_deg = rotErrDeg(T_world_kf, truth);
  const auto candidate = grid.relocalise(frame, keyframe, T_world_kf, T_world_kf);  // prediction: no motion
  ASSERT_TRUE(candidate.has_value());
  std::printf("grid relocaliser: motion %.1f deg / %.3f m, candidate off by %.2f deg / %.4f m\n", motion_deg,
              transErr(T_world_kf, truth), rotErrDeg(*candidate, truth), transErr(*candidate, truth));
  EXPECT_GT(motion_deg, 10.0) << "the test needs a motion ICP alone does not bridge";
  EXPECT_LT(rotErrDeg(*candidate, truth), 3.0);
  EXPECT_LT(transErr(*candidate, truth), 0.05);
}

TEST(Recovery, RelocalisersReuseAFramesPreparationOnlyForThatFrame) {
  // On a run of recovered frames each frame becomes the next keyframe: its features and contours, prepared when it
  // was the frame at hand, are reused as the keyframe's. The candidates must be exactly those of a relocaliser
  // that prepares everything afresh, and an image that only shares the timestamp must not reuse them.
  synth::SynthOptions so;
  so.trajectory = "fast-rotation";
  so.frames = 20;
  const synth::Generator gen(so);
  TrackerConfig config;
  const PinholeCamera camera = gen.sensor().camera;
  const RgbdFrame f4 = gen.render(4), f8 = gen.render(8), f12 = gen.render(12);
  RgbdFrame impostor = gen.render(10);  // f8's timestamp, other images
  impostor.timestamp = f8.timestamp;
  const auto& gt = gen.groundTruth();
  const Eigen::Isometry3d T4 = gt[4].T_world_cam, T8 = gt[8].T_world_cam;
  using Make = std::function<std::unique_ptr<Relocaliser>()>;
  for (const auto& [name, make] : std::vector<std::pair<std::string, Make>>{
           {"grid", [&] { return std::make_unique<GridRelocaliser>(config, camera); }},
           {"features", [&] {
              return std::make_unique<FeatureRelocaliser>(config.robust.features, config.robust.recovery, camera);
            }}}) {
    SCOPED_TRACE(name);
    auto fresh = [&](const RgbdFrame& frame, const RgbdFrame& keyframe) {
      return make()->relocalise(frame, keyframe, T8, T8);
    };
    const auto expected = fresh(f12, f8), expected_impostor = fresh(f12, impostor);
    ASSERT_TRUE(expected && expected_impostor);
    ASSERT_FALSE(expected->matrix() == expected_impostor->matrix()) << "the keyframes must lead to other candidates";

    const auto reusing = make();
    ASSERT_TRUE(reusing->relocalise(f8, f4, T4, T4));
    const auto reused = reusing->relocalise(f12, f8, T8, T8);  // f8's preparation, made in the call before
    ASSERT_TRUE(reused);
    EXPECT_TRUE(reused->matrix() == expected->matrix());

    const auto other = make();
    ASSERT_TRUE(other->relocalise(f8, f4, T4, T4));
    const auto not_reused = other->relocalise(f12, impostor, T8, T8);
    ASSERT_TRUE(not_reused);
    EXPECT_TRUE(not_reused->matrix() == expected_impostor->matrix());

    // Prepared ahead (RecoveringTracker runs it beside the verification of "no motion"): pending counts the
    // images still to prepare, preparing again is a no-op, and the candidate is the one prepared in the call.
    const auto ahead = make();
    EXPECT_EQ(ahead->preparationsPending(f8, f4), 2);
    ahead->prepare(f8, f4);
    EXPECT_EQ(ahead->preparationsPending(f8, f4), 0);
    ahead->prepare(f8, f4);
    ASSERT_TRUE(ahead->relocalise(f8, f4, T4, T4));
    EXPECT_EQ(ahead->preparationsPending(f12, f8), 1);  // f8 is kept as the keyframe's
    EXPECT_EQ(ahead->preparationsPending(f12, impostor), 2);
    ahead->prepare(f12, f8);
    EXPECT_EQ(ahead->preparationsPending(f12, f8), 0);
    const auto prepared = ahead->relocalise(f12, f8, T8, T8);
    ASSERT_TRUE(prepared);
    EXPECT_TRUE(prepared->matrix() == expected->matrix());
  }
}
