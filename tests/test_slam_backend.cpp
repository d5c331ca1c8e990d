// The back-end end to end on a synthetic loop with Kinect noise and two deterministic odometry drifts: loop closure
// lowers the ATE (by half where the drift is observable by loops), every active edge is consistent with the ground
// truth under its own covariance, the synchronous mode is bit-identical run to run, a deliberately false loop is
// rejected, and the threaded mode gives the synchronous result (same sub-maps, loops and ATE).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#if defined(__linux__)
#include <sys/resource.h>
#include <unistd.h>
#endif

#include "rgbdslam/backend/slam_backend.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/core/se3.h"
#include "rgbdslam/synth/generator.h"
#include "scene_fixture.h"
#include "test_util.h"

using namespace rgbdslam;

namespace {

/// The loop sequence: 12 s orbiting the middle of the room looking out at every wall (a full turn, back to the
/// first pose), Kinect noise, every 3rd frame kept (10 Hz).
synth::SynthOptions loopSequence() {
  synth::SynthOptions so;
  so.scene = "room";
  so.trajectory = "loop";
  so.frames = 360;
  so.noise = "kinect";
  return so;
}
constexpr int kStep = 3;
/// Threaded vs sync ATE: the same graph, summed in another order by TBB's reductions.
constexpr double kThreadedAteTolerance = 1e-4;
/// An edge whose error against the ground truth exceeds the 99.9 % quantile of chi2 with 6 degrees of freedom
/// claims more precision than it has.
constexpr double kChi2Quantile999 = 22.46;

struct Sequence {
  std::vector<RgbdFrame> frames;
  Trajectory odometry, truth;
};

/// The frames and ground truth of one and a third laps: the loop returns exactly to its first pose, so going on
/// with its first frames again is continuous motion, and the second lap's sub-maps start next to the first lap's
/// (loop candidates). Rendered once (rendering dominates this test's time).
const Sequence& renderedLoop() {
  static const Sequence seq = [] {
    Sequence s;
    const synth::Generator gen(loopSequence());
    const int lap = gen.frames() / kStep;
    const double lap_seconds = lap * kStep / gen.options().fps;
    for (int i = 0; i < lap + lap / 3; ++i) {
      const int k = (i % lap) * kStep;
      RgbdFrame f = i < lap ? gen.render(k) : s.frames[i - lap];
      f.index = i;
      f.timestamp = gen.timestamp(k) + (i / lap) * lap_seconds;
      s.truth.push_back({f.timestamp, gen.groundTruth()[k].T_world_cam});
      s.frames.push_back(std::move(f));
    }
    return s;
  }();
  return seq;
}

/// The odometry is the ground truth with a deterministic drift twist (rho, phi) composed onto every frame-to-frame
/// motion. The real trackers drift far less on this clean synthetic loop (the default one ~1 cm over 300 frames) or
/// fail outright when weakened, and tracking 160 frames would cost most of the test budget; the back-end only sees
/// poses and images.
Sequence withDrift(const Vector6d& drift) {
  Sequence s = renderedLoop();
  Eigen::Isometry3d T_world_odo = s.truth[0].T_world_cam;
  for (std::size_t i = 0; i < s.truth.size(); ++i) {
    if (i > 0)
      T_world_odo = T_world_odo * s.truth[i - 1].T_world_cam.inverse() * s.truth[i].T_world_cam * se3::exp(drift);
    s.odometry.push_back({s.truth[i].timestamp, T_world_odo});
  }
  return s;
}

/// 1.2 mm sideways, 0.06 deg yaw and 0.02 deg roll per frame. The camera orbits looking outwards, so "sideways" is
/// along the path: a 4 % scale error of the orbit, which closes on itself and which no loop can observe (with exact
/// loops the ATE falls only from 0.030 to 0.020-0.021 m, the orbit's radius staying 4 % too large).
const Sequence& alongTrackDrift() {
  static const Sequence seq = [] {
    Vector6d drift;
    drift << 0.0012, 0.0, 0.0, 0.0, 0.06 * M_PI / 180, 0.02 * M_PI / 180;
    return withDrift(drift);
  }();
  return seq;
}

/// 0.1 deg yaw and 0.02 deg roll per frame (12 deg per lap): a rotational drift, which loops observe.
const Sequence& rotationalDrift() {
  static const Sequence seq = [] {
    Vector6d drift;
    drift << 0.0, 0.0, 0.0, 0.0, 0.1 * M_PI / 180, 0.02 * M_PI / 180;
    return withDrift(drift);
  }();
  return seq;
}

/// Per edge: its measurement's error against the ground truth (node i = the true pose of sub-map i's first frame),
/// e = the edge error of pose_graph.h at the true poses, and its Mahalanobis norm e^T I e under the edge's claimed
/// information (chi2 with 6 degrees of freedom when the covariance is calibrated: mean 6).
struct EdgeCheck {
  EdgeKind kind;
  int from, to;
  bool active;
  double chi2, translation_error, rotation_error_deg;
};

std::vector<EdgeCheck> checkEdges(const BackendResult& r, const Trajectory& truth) {
  PoseGraph true_graph = r.graph;
  for (std::size_t i = 0; i < r.submap_first_frame.size(); ++i)
    true_graph.T_world_node[i] = truth[r.submap_first_frame[i]].T_world_cam;
  std::vector<EdgeCheck> out;
  for (const auto& e : r.graph.edges) {
    const Vector6d err = edgeError(true_graph, e);
    out.push_back({e.kind, e.from, e.to, e.active, err.dot(e.information * err), err.head<3>().norm(),
                   err.tail<3>().norm() * 180 / M_PI});
  }
  return out;
}

void printEdges(const std::vector<EdgeCheck>& edges) {
  for (const auto& c : edges)
    std::cout << (c.kind == EdgeKind::Loop ? "loop " : "seq  ") << c.from << "->" << c.to
              << (c.active ? "" : " (inactive)") << " error " << c.translation_error * 1000 << " mm / "
              << c.rotation_error_deg << " deg, chi2 " << c.chi2 << "\n";
}

double ate(const Trajectory& truth, const Trajectory& estimate) { return computeAte(truth, estimate).error.rmse; }

BackendResult runBackend(const BackendOptions& o, const Sequence& s, const std::vector<PoseGraphEdge>& inject = {}) {
  const synth::Generator gen(loopSequence());
  SlamBackend backend(o, gen.sensor().camera);
  for (const auto& e : inject) backend.injectLoop(e);
  for (std::size_t i = 0; i < s.frames.size(); ++i) backend.addFrame(s.frames[i], s.odometry[i].T_world_cam, 1.0);
  return backend.finish();
}

std::size_t acceptedLoops(const BackendResult& r) {
  std::size_t n = 0;
  for (const auto& l : r.loops) n += l.accepted && !l.deactivated && l.reason != "injected";  // incl. confirming
  return n;
}

/// Every active edge is consistent with the ground truth under its own covariance (chi2 check per edge).
void expectCalibratedEdges(const BackendResult& r, const Trajectory& truth) {
  for (const auto& c : checkEdges(r, truth)) {
    if (!c.active) continue;
    EXPECT_LT(c.chi2, kChi2Quantile999) << (c.kind == EdgeKind::Loop ? "loop " : "sequential edge ") << c.from << "->"
                                        << c.to << ": error " << c.translation_error * 1000 << " mm / "
                                        << c.rotation_error_deg << " deg";
  }
}

/// The threaded run gives the sync run's sub-maps, loop verdicts and ATE (up to floating-point reduction order).
void expectThreadedMatchesSync(const BackendOptions& sync_options, const Sequence& s,
                               const BackendResult& sync_result) {
  BackendOptions o = sync_options;
  o.sync = false;
  o.queue_capacity = 1;  // the front-end (which never waits) runs far ahead: sub-maps pile up pending
  const BackendResult r = runBackend(o, s);
  ASSERT_EQ(r.trajectory.size(), s.frames.size());
  for (const auto& p : r.trajectory) ASSERT_TRUE(p.T_world_cam.matrix().allFinite());
  EXPECT_EQ(r.submaps, sync_result.submaps);
  EXPECT_EQ(r.submap_first_frame, sync_result.submap_first_frame);
  ASSERT_EQ(r.loops.size(), sync_result.loops.size());
  for (std::size_t k = 0; k < r.loops.size(); ++k) {
    EXPECT_EQ(r.loops[k].from, sync_result.loops[k].from) << "loop " << k;
    EXPECT_EQ(r.loops[k].to, sync_result.loops[k].to) << "loop " << k;
    EXPECT_EQ(r.loops[k].accepted && !r.loops[k].deactivated,
              sync_result.loops[k].accepted && !sync_result.loops[k].deactivated)
        << "loop " << k;
  }
  const double ate_threads = ate(s.truth, r.trajectory), ate_sync = ate(s.truth, sync_result.trajectory);
  const auto& q = r.report.at("queues");
  std::cout << "threaded mode: ATE " << ate_threads << " m (sync " << ate_sync << " m); pending sub-maps max "
            << q.at("pending").at("max_length") << ", deferred pushes " << q.at("pending").at("deferred_pushes")
            << "\n";
  EXPECT_NEAR(ate_threads, ate_sync, kThreadedAteTolerance);
  EXPECT_LE(q.at("submap_queue").at("max_length").get<int>(), 1);
  EXPECT_EQ(q.at("submap_queue").at("pushes").get<std::size_t>(), r.submaps);
  EXPECT_LE(q.at("pending").at("deferred_pushes").get<std::size_t>(), r.submaps);
  EXPECT_EQ(q.at("pending").at("max_length").get<std::size_t>() > 0,
            q.at("pending").at("deferred_pushes").get<std::size_t>() > 0);
  EXPECT_EQ(r.report.at("latency").at("count").get<std::size_t>(), r.submaps);
  for (const char* k : {"tracking", "fusion", "frontend", "registration", "loop_search", "optimisation", "map_creation"})
    EXPECT_TRUE(r.report.at("timing").contains(k)) << k;
  for (std::size_t i = 0; i < s.frames.size(); ++i) EXPECT_EQ(r.trajectory[i].timestamp, s.frames[i].timestamp);
}

/// RGBDSLAM_DEBUG_BACKEND=1: every edge and loop candidate against the ground truth, and the ATE of the chain alone
/// and with exact loops (the true transform for every candidate pair): the best any loop verification can do.
void debugReport(const BackendOptions& o, const Sequence& s, const BackendResult& a) {
  printEdges(checkEdges(a, s.truth));
  auto truthNode = [&](int i) { return s.truth[a.submap_first_frame[i]].T_world_cam; };
  std::vector<PoseGraphEdge> exact;
  for (const auto& l : a.loops) {
    const Eigen::Isometry3d T_true = truthNode(l.from).inverse() * truthNode(l.to);
    const Eigen::Isometry3d d = T_true.inverse() * l.T_from_to;
    std::cout << "candidate " << l.from << "->" << l.to << (l.accepted && !l.deactivated ? " accepted" : " rejected")
              << (l.deactivated ? " by the optimisation" : "") << " " << l.reason << "; true error "
              << d.translation().norm() * 1000 << " mm / " << Eigen::AngleAxisd(d.linear()).angle() * 180 / M_PI
              << " deg\n";
    PoseGraphEdge e;
    e.from = l.from;
    e.to = l.to;
    e.T_from_to = T_true;
    e.information = Matrix6d::Identity() * 1e4;
    exact.push_back(e);
  }
  BackendOptions no_loops = o;
  no_loops.loop_max_candidates = 0;
  std::cout << "chain only ATE " << ate(s.truth, runBackend(no_loops, s).trajectory) << " m, exact loops ATE "
            << ate(s.truth, runBackend(no_loops, s, exact).trajectory) << " m\n";
}

/// The back-end options for alongTrackDrift(): the synthetic odometry's drift (a fixed per-frame bias) is modelled
/// by the drift sigmas of before issue 17; the defaults are calibrated on real data (docs/backend.md).
BackendOptions alongTrackDriftOptions() {
  BackendOptions o;
  o.sync = true;
  o.odometry_sigma_translation = 0.02;
  o.odometry_sigma_rotation_deg = 1.0;
  return o;
}

}  // namespace

// The drift of alongTrackDrift() is mostly a scale error of the orbit that loops cannot observe: exact loops for
// every candidate pair give 0.0204 m against 0.0299 m odometry (-32 %), so the -50 % target is out of reach here;
// the back-end's loops come close to exact ones (measured 0.0207 m, -31 %), asserted with a margin.
TEST(SlamBackend, LoopClosureLowersTheAteAndSyncIsBitIdentical) {
  const Sequence& s = alongTrackDrift();
  const BackendOptions o = alongTrackDriftOptions();
  const BackendResult a = runBackend(o, s);
  const double ate_odometry = ate(s.truth, s.odometry);
  const double ate_backend = ate(s.truth, a.trajectory);
  std::cout << "odometry ATE " << ate_odometry << " m, with loop closure " << ate_backend << " m; " << a.submaps
            << " sub-maps, " << acceptedLoops(a) << " loops accepted of " << a.loops.size() << " candidates\n";
  if (std::getenv("RGBDSLAM_DEBUG_BACKEND")) debugReport(o, s, a);
  ASSERT_EQ(a.trajectory.size(), s.frames.size());
  EXPECT_GT(ate_odometry, 0.02) << "the odometry should drift enough for the test to mean something";
  // Issue 17: the two loops 130 mm off that verification used to accept (and the optimisation deactivated) are
  // now rejected by the view test; the three good ones remain (one only confirms the graph).
  EXPECT_GE(acceptedLoops(a), 3u);
  // Measured 0.0220 vs 0.0299 m (-26 %; -31 % before issue 17): the good loop 1->12 only confirms the graph and is
  // not used (innovation gate), and the bound of exact loops is -32 %.
  EXPECT_LE(ate_backend, 0.78 * ate_odometry);
  expectCalibratedEdges(a, s.truth);
  EXPECT_EQ(a.graph.T_world_node.size(), a.submaps);
  EXPECT_FALSE(a.cloud.points.empty());
  EXPECT_EQ(a.cloud.colours.size(), a.cloud.points.size());

  const BackendResult b = runBackend(o, s);
  ASSERT_EQ(b.trajectory.size(), a.trajectory.size());
  for (std::size_t i = 0; i < a.trajectory.size(); ++i)
    ASSERT_TRUE(a.trajectory[i].T_world_cam.matrix() == b.trajectory[i].T_world_cam.matrix()) << "frame " << i;
  EXPECT_EQ(toG2oText(a.graph), toG2oText(b.graph));
  ASSERT_EQ(a.cloud.points.size(), b.cloud.points.size());
  for (std::size_t i = 0; i < a.cloud.points.size(); ++i) ASSERT_TRUE(a.cloud.points[i] == b.cloud.points[i]);

  // A deliberately false loop: the last sub-map but one claimed to sit 0.6 m from the first, confidently.
  PoseGraphEdge wrong;
  wrong.from = 0;
  wrong.to = int(a.submaps) - 2;
  wrong.T_from_to = a.graph.T_world_node[0].inverse() * a.graph.T_world_node[wrong.to];
  wrong.T_from_to.translation() += Eigen::Vector3d(0.6, 0.0, 0.0);
  wrong.information = Matrix6d::Identity() * 1e4;
  const BackendResult c = runBackend(o, s, {wrong});
  bool found = false;
  for (const auto& l : c.loops)
    if (l.reason.rfind("injected", 0) == 0) {
      found = true;
      EXPECT_TRUE(l.deactivated) << "the false loop should be rejected by the optimisation";
    }
  EXPECT_TRUE(found);
  const double ate_false = ate(s.truth, c.trajectory);
  std::cout << "with a false loop injected: ATE " << ate_false << " m\n";
  EXPECT_NEAR(ate_false, ate_backend, 1e-3);

  expectThreadedMatchesSync(o, s, a);
}

TEST(SlamBackend, ATightLoopRegistrationSkipsTheTurnedStartsWithTheSameResult) {
  // The turned starts are for a seed in the wrong basin: after a first registration that pairs >= 99 % of the
  // landmarks they are skipped. The same candidates pass and fail verification and the trajectory is as good;
  // here one loop (2-13) then keeps the first start's fit (rmse 21 mm, confirming the graph, not used) where a
  // turned start found a tighter one at the same inlier ratio (18 mm, used), with the same ATE.
  const Sequence& s = alongTrackDrift();
  BackendOptions o = alongTrackDriftOptions();
  const BackendResult skipping = runBackend(o, s);
  o.loop_seed_skip_inlier_ratio = 2.0;  // always every start
  const BackendResult all = runBackend(o, s);
  const int every = 1 + 2 * o.loop_seed_turns;
  ASSERT_EQ(skipping.loops.size(), all.loops.size());
  int skipped = 0;
  for (std::size_t k = 0; k < all.loops.size(); ++k) {
    const LoopRecord &a = all.loops[k], &b = skipping.loops[k];
    EXPECT_EQ(a.starts, every);
    if (b.starts == 1) {
      ++skipped;
      EXPECT_GE(b.inlier_ratio, 0.99);
    } else {
      EXPECT_EQ(b.starts, every);
      // All starts tried: the same result (up to the reductions' reassociation).
      EXPECT_TRUE(b.T_from_to.matrix().isApprox(a.T_from_to.matrix(), 1e-6)) << a.from << "-" << a.to;
    }
    EXPECT_EQ(a.from, b.from);
    EXPECT_EQ(a.to, b.to);
    EXPECT_EQ(a.accepted, b.accepted) << a.from << "-" << a.to;  // verified either way
  }
  EXPECT_GT(skipped, 0) << "no candidate registered tightly: the test shows nothing";
  ASSERT_EQ(skipping.trajectory.size(), all.trajectory.size());
  EXPECT_NEAR(ate(s.truth, skipping.trajectory), ate(s.truth, all.trajectory), 1e-4);
}

// A rotational drift (12 deg per lap) is what loops observe: the -50 % target holds, in both modes.
TEST(SlamBackend, LoopClosureHalvesTheAteOfARotationalDrift) {
  const Sequence& s = rotationalDrift();
  BackendOptions o;
  o.sync = true;
  o.odometry_sigma_translation = 0.02;  // the synthetic drift's model, as above
  o.odometry_sigma_rotation_deg = 1.0;
  const BackendResult a = runBackend(o, s);
  const double ate_odometry = ate(s.truth, s.odometry), ate_backend = ate(s.truth, a.trajectory);
  std::cout << "odometry ATE " << ate_odometry << " m, with loop closure " << ate_backend << " m; " << a.submaps
            << " sub-maps, " << acceptedLoops(a) << " loops accepted of " << a.loops.size() << " candidates\n";
  if (std::getenv("RGBDSLAM_DEBUG_BACKEND")) debugReport(o, s, a);
  ASSERT_EQ(a.trajectory.size(), s.frames.size());
  EXPECT_GT(ate_odometry, 0.03);
  // Issue 17: 0->11 (100 mm off) and 0->12 (260 mm off) are now rejected by the view test.
  EXPECT_GE(acceptedLoops(a), 1u);
  EXPECT_LE(ate_backend, 0.5 * ate_odometry);
  expectCalibratedEdges(a, s.truth);
  expectThreadedMatchesSync(o, s, a);
}

// The hand-over between two sub-maps is registered only where the front-end lost track between them
// (backend.sequential_registration: after-loss); elsewhere the edge is the front-end's motion, so without loops the
// graph is the odometry. `always` (seed 002 Sect. III-2) registers every hand-over.
TEST(SlamBackend, HandOversAreRegisteredOnlyAfterALoss) {
  const Sequence& s = alongTrackDrift();
  BackendOptions o;
  o.sync = true;
  o.loop_max_candidates = 0;
  const BackendResult a = runBackend(o, s);
  ASSERT_GE(a.submaps, 4u);
  EXPECT_EQ(a.report.at("sequential_registration").get<std::string>(), "after-loss");
  EXPECT_EQ(a.report.at("sequential_registrations").get<std::size_t>(), 0u);
  ASSERT_EQ(a.trajectory.size(), s.odometry.size());
  for (std::size_t i = 0; i < s.odometry.size(); ++i)
    ASSERT_TRUE(a.trajectory[i].T_world_cam.isApprox(s.odometry[i].T_world_cam, 1e-9)) << "frame " << i;

  BackendOptions always = o;
  always.sequential_registration = SequentialRegistration::Always;
  const BackendResult b = runBackend(always, s);
  EXPECT_EQ(b.submaps, a.submaps);
  EXPECT_EQ(b.report.at("sequential_registrations").get<std::size_t>(), a.submaps - 1);
  double moved = 0;  // the registrations move the chain off the odometry
  for (std::size_t i = 0; i < s.odometry.size(); ++i)
    moved = std::max(moved, (b.trajectory[i].T_world_cam.translation() - s.odometry[i].T_world_cam.translation()).norm());
  EXPECT_GT(moved, 1e-4);

  // A frame rejected just before the third sub-map's first frame: that hand-over, and only it, is registered.
  const std::size_t first = a.submap_first_frame.at(2);
  ASSERT_GE(first, a.submap_first_frame.at(1) + 2);
  const synth::Generator gen(loopSequence());
  SlamBackend backend(o, gen.sensor().camera);
  for (std::size_t i = 0; i < s.frames.size(); ++i) {
    if (i + 1 == first)
      backend.addRejectedFrame(s.frames[i].index, s.frames[i].timestamp, s.odometry[i].T_world_cam, 1.0);
    else
      backend.addFrame(s.frames[i], s.odometry[i].T_world_cam, 1.0);
  }
  const BackendResult c = backend.finish();
  EXPECT_EQ(c.submap_first_frame, a.submap_first_frame);
  EXPECT_EQ(c.report.at("sequential_registrations").get<std::size_t>(), 1u);

  EXPECT_EQ(parseSequentialRegistration("never"), SequentialRegistration::Never);
  EXPECT_EQ(toString(parseSequentialRegistration(toString(SequentialRegistration::AfterLoss))), "after-loss");
  EXPECT_THROW(parseSequentialRegistration("sometimes"), Error);
}

// Issue 17, "one bad edge": a wrong recovery early in the second lap (say the tracker re-locked onto the first lap's
// surface 12 cm / 3 deg off) puts the whole error into one step of an otherwise exact odometry. The loops then see
// it; the optimisation must take it out of that step, not spread it over the lap. The front-end reports the frame
// as an unconfirmed recovery (its distance from the motion prior), which widens exactly that edge.
TEST(SlamBackend, AnUnconfirmedRecoveryTakesTheLoopsCorrection) {
  const Sequence exact = withDrift(Vector6d::Zero());
  const std::size_t lap = exact.frames.size() * 3 / 4;  // renderedLoop(): a lap and a third
  Eigen::Isometry3d jump = Eigen::Isometry3d::Identity();
  jump.linear() = Eigen::AngleAxisd(3.0 * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  jump.translation() = Eigen::Vector3d(0.12, 0.0, 0.0);
  // The odometry jumps at frame `glitch`, which is reported unconfirmed; so, with a tiny departure, is the frame
  // before it when `before_too` (a recovery that was right).
  const auto run = [&](std::size_t glitch, bool before_too, double scale, Sequence& s, bool forward = false) {
    s = exact;
    const Eigen::Isometry3d J = forward ? jump.inverse() : jump;
    for (std::size_t i = glitch; i < s.odometry.size(); ++i)
      s.odometry[i].T_world_cam = s.truth[glitch].T_world_cam * J * s.truth[glitch].T_world_cam.inverse() *
                                  s.truth[i].T_world_cam;
    BackendOptions o;
    o.sync = true;
    o.unconfirmed_sigma_scale = scale;
    const synth::Generator gen(loopSequence());
    SlamBackend backend(o, gen.sensor().camera);
    for (std::size_t i = 0; i < s.frames.size(); ++i) {
      UnconfirmedMotion u;
      if (i == glitch) u = {0.12, 3.0 * M_PI / 180};
      if (before_too && i + 1 == glitch) u = {0.003, 0.2 * M_PI / 180};
      backend.addFrame(s.frames[i], s.odometry[i].T_world_cam, 1.0, false, u);
    }
    return backend.finish();
  };
  const auto worstError = [](const Sequence& s, const BackendResult& r) {
    double worst = 0;
    for (std::size_t i = 0; i < s.frames.size(); ++i)
      worst = std::max(worst, (r.trajectory[i].T_world_cam.translation() - s.truth[i].T_world_cam.translation()).norm());
    return worst;
  };
  Sequence s;
  const std::size_t glitch = lap + 4;
  const BackendResult drift_only = run(glitch, false, 0.0, s);
  const BackendResult widened = run(glitch, false, BackendOptions{}.unconfirmed_sigma_scale, s);
  const double ate_odometry = ate(s.truth, s.odometry), ate_widened = ate(s.truth, widened.trajectory),
               ate_drift_only = ate(s.truth, drift_only.trajectory);
  std::cout << "odometry ATE " << ate_odometry << " m; optimised: widened edge " << ate_widened
            << " m, drift model only " << ate_drift_only << " m; loops used " << acceptedLoops(widened) << "\n";
  if (std::getenv("RGBDSLAM_DEBUG_BACKEND")) printEdges(checkEdges(widened, s.truth));
  ASSERT_GE(acceptedLoops(widened), 1u);
  // Every frame ends near the truth: those before the glitch stay, and the glitch's own sub-map's frames from it on
  // follow the next node (measured: at most 2.4 mm; the odometry is 12 cm off after the glitch).
  EXPECT_LT(worstError(s, widened), 0.01);
  // Measured 0.0009 m against 0.0438 (odometry) and 0.0363 (the drift model only spreads the error over the lap).
  EXPECT_LT(ate_widened, 0.1 * ate_odometry);
  EXPECT_LT(ate_widened, 0.25 * ate_drift_only);

  // The glitch on a sub-map's first frame (a jump along the path, so that the sub-map still starts there), after a
  // right recovery: the frames before it keep their own node (the odometry to the glitch's node is not continuous).
  BackendOptions o;
  o.sync = true;
  const std::vector<std::size_t> boundaries = runBackend(o, exact).submap_first_frame;
  const std::size_t first = *std::upper_bound(boundaries.begin(), boundaries.end(), lap);
  const BackendResult on_first = run(first, true, BackendOptions{}.unconfirmed_sigma_scale, s, /*forward=*/true);
  ASSERT_TRUE(std::count(on_first.submap_first_frame.begin(), on_first.submap_first_frame.end(), first));
  const double worst_on_first = worstError(s, on_first);
  std::cout << "glitch on a sub-map's first frame, " << first << ": ATE "
            << ate(s.truth, on_first.trajectory) << " m, worst frame " << worst_on_first << " m\n";
  EXPECT_LT(worst_on_first, 0.02);  // measured 10.5 mm; 120 mm when the frame before followed the glitch's node
  EXPECT_THROW(run(glitch, false, -1.0, s), Error);
}

#if defined(__linux__)
namespace {
/// How many of this process's threads run at the given nice value (/proc/self/task/*/stat, field 19).
int threadsAtNice(int nice) {
  int count = 0;
  for (const auto& task : std::filesystem::directory_iterator("/proc/self/task")) {
    std::ifstream in(task.path() / "stat");
    std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const std::size_t close = stat.rfind(')');  // the name may hold spaces
    if (close == std::string::npos) continue;
    std::istringstream fields(stat.substr(close + 2));
    std::string field;
    for (int k = 3; k <= 19 && fields >> field; ++k)
      if (k == 19 && std::atoi(field.c_str()) == nice) ++count;
  }
  return count;
}
}  // namespace

TEST(SlamBackend, HandlerThreadsRunBelowTheFrameLoop) {
  const synth::Generator gen(loopSequence());
  const int own = getpriority(PRIO_PROCESS, static_cast<id_t>(gettid()));  // a niced test run starts higher
  if (own > 10) GTEST_SKIP() << "this test runs at nice " << own << ": its threads cannot go back to 10";
  for (const int nice : {10, 0}) {
    const int expected = nice > 0 ? nice : own;  // 0: the handlers keep the priority they inherit
    const int before = threadsAtNice(expected);
    BackendOptions o;
    o.thread_nice = nice;
    SlamBackend backend(o, gen.sensor().camera);
    // The three handlers lower their own priority first thing: wait for them to have started.
    const Timer waited;
    while (threadsAtNice(expected) < before + 3 && waited.elapsedMs() < 5000.0)
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    EXPECT_EQ(threadsAtNice(expected), before + 3) << "thread_nice " << nice;
    backend.finish();
  }
}
#endif

TEST(SlamBackend, BadInputIsAnError) {
  const synth::Generator gen(loopSequence());
  BackendOptions o;
  o.submap_translation = 0;
  EXPECT_NE(test::errorOf([&] { SlamBackend b(o, gen.sensor().camera); }).find("submap_translation"),
            std::string::npos);
  o = {};
  o.loop_seed_turns = -1;
  EXPECT_NE(test::errorOf([&] { SlamBackend b(o, gen.sensor().camera); }).find("loop_seed_turns"), std::string::npos);
  o = {};
  o.loop_alpha = 2.0f;
  EXPECT_NE(test::errorOf([&] { SlamBackend b(o, gen.sensor().camera); }).find("loop_alpha"), std::string::npos);
  o = {};
  o.thread_nice = 20;
  EXPECT_NE(test::errorOf([&] { SlamBackend b(o, gen.sensor().camera); }).find("thread_nice"), std::string::npos);
  o.thread_nice = -1;
  EXPECT_NE(test::errorOf([&] { SlamBackend b(o, gen.sensor().camera); }).find("thread_nice"), std::string::npos);
  o = {};
  o.sync = true;
  SlamBackend b(o, gen.sensor().camera);
  Eigen::Isometry3d nan_pose = Eigen::Isometry3d::Identity();
  nan_pose.translation().x() = std::nan("");
  RgbdFrame f;
  EXPECT_NE(test::errorOf([&] { b.addFrame(f, nan_pose); }).find("non-finite"), std::string::npos);
  EXPECT_NE(test::errorOf([&] { b.addFrame(f, Eigen::Isometry3d::Identity(), 0.0, false, {std::nan(""), 0.0}); })
                .find("invalid unconfirmed motion"),
            std::string::npos);
  EXPECT_NE(test::errorOf([&] { b.addFrame(f, Eigen::Isometry3d::Identity(), 0.0, false, {0.0, -1.0}); })
                .find("invalid unconfirmed motion"),
            std::string::npos);
  const BackendResult r = b.finish();  // no frames: empty but valid
  EXPECT_TRUE(r.trajectory.empty());
  EXPECT_THROW(b.finish(), Error);
}

namespace {

/// A view of the planes with a grey texture fixed to the world (period ~0.2 m), as an RgbdFrame.
RgbdFrame texturedView(const PinholeCamera& cam, const Eigen::Isometry3d& T_world_cam,
                       const std::vector<test::Plane>& planes) {
  RgbdFrame f;
  f.depth = test::renderPlanes(cam, T_world_cam, planes);
  f.colour = ColourImage(cam.width, cam.height);
  for (int v = 0; v < cam.height; ++v)
    for (int u = 0; u < cam.width; ++u) {
      const float z = f.depth(u, v);
      if (!(z > 0)) continue;
      const Eigen::Vector3d p = T_world_cam * cam.backproject(u, v, z);
      const double g = 128 + 100 * std::sin(30 * p.x() + 7 * p.z()) * std::cos(30 * p.y() - 5 * p.z());
      const auto c = std::uint8_t(std::clamp(g, 0.0, 255.0));
      f.colour(u, v) = {c, c, c};
    }
  return f;
}

}  // namespace

// Issue 17's loop verification: two views of the box room 10 cm / 6 deg apart agree once aligned by the true
// transform; 8 cm along the view direction (tolerance 2 cm + 0.3 cm/m^2 z^2) puts surfaces in the other view's free space; a 5 cm slide along a single
// flat wall is invisible to the depth test but not to the grey correlation.
TEST(SlamBackend, ViewConsistencySeparatesTrueFromWrongAlignments) {
  const PinholeCamera cam = test::testCamera();
  Eigen::Isometry3d T_world_a = Eigen::Isometry3d::Identity(), T_world_b = Eigen::Isometry3d::Identity();
  T_world_b.translation() = Eigen::Vector3d(0.08, -0.03, 0.05);
  T_world_b.linear() = Eigen::AngleAxisd(6 * M_PI / 180, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  const auto room = test::boxRoom();
  const CompactView a = makeCompactView(texturedView(cam, T_world_a, room), cam, 4);
  const CompactView b = makeCompactView(texturedView(cam, T_world_b, room), cam, 4);
  EXPECT_EQ(a.depth.width(), 80);
  const Eigen::Isometry3d T_a_b = T_world_a.inverse() * T_world_b;
  const ViewConsistency good = viewConsistency(b, a, T_a_b, 0.02, 0.003);
  EXPECT_GT(good.overlap, 0.8);
  EXPECT_GT(good.consistent, 0.9);   // measured 0.949 (z-buffer rounding at 1/4 resolution)
  EXPECT_LT(good.free_space, 0.05);  // measured 0.026
  EXPECT_GT(good.ncc, 0.8);
  Eigen::Isometry3d forward = Eigen::Isometry3d::Identity();
  forward.translation().z() = 0.08;
  const ViewConsistency pushed = viewConsistency(b, a, forward * T_a_b, 0.02, 0.003);
  EXPECT_LT(pushed.consistent, 0.6);
  EXPECT_GT(pushed.free_space, 0.2);

  const std::vector<test::Plane> wall = {{{0, 0, 1}, 2.0}};
  const CompactView wa = makeCompactView(texturedView(cam, T_world_a, wall), cam, 4);
  const CompactView wb = makeCompactView(texturedView(cam, T_world_b, wall), cam, 4);
  Eigen::Isometry3d slide = Eigen::Isometry3d::Identity();
  slide.translation().x() = 0.05;
  const ViewConsistency w_good = viewConsistency(wb, wa, T_a_b, 0.02, 0.01);
  const ViewConsistency w_slid = viewConsistency(wb, wa, slide * T_a_b, 0.02, 0.01);
  EXPECT_GT(w_good.ncc, 0.8);
  EXPECT_GT(w_slid.consistent, 0.95);  // geometry cannot tell
  EXPECT_LT(w_slid.ncc, 0.3);
  // Without colour the photometric test is off (ncc = -2), never a rejection.
  RgbdFrame no_colour = texturedView(cam, T_world_b, room);
  no_colour.colour = {};
  EXPECT_EQ(viewConsistency(makeCompactView(no_colour, cam, 4), a, T_a_b, 0.02, 0.01).ncc, -2);
}
