// The Slam facade (pipeline/slam.h): estimate, judge, commit. A frame the health check rejects never reaches the
// map; the facade gives the same poses as `rgbdslam run`; the tracker registry is the one list of trackers.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <iostream>
#include <optional>
#include <set>

#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/io/frame_source.h"
#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/mapping/block_hash.h"
#include "rgbdslam/mapping/tsdf_volume.h"
#include "rgbdslam/odometry/frame_to_model.h"
#include "rgbdslam/odometry/masking_tracker.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/pipeline/slam.h"
#include "rgbdslam/pipeline/source_factory.h"
#include "rgbdslam/synth/generator.h"
#include "test_util.h"

using namespace rgbdslam;

namespace {

/// FNV-1a over every block's coordinate and bytes, blocks in coordinate order: equal digests = bit-identical map.
std::uint64_t volumeDigest(const TsdfVolume& volume) {
  std::vector<BlockCoord> coords = volume.blockCoords();
  std::sort(coords.begin(), coords.end(), BlockCoordLess{});
  std::uint64_t h = 1469598103934665603ull;
  auto mix = [&h](const void* data, std::size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
  };
  for (const BlockCoord& c : coords) {
    const int xyz[3] = {c.x(), c.y(), c.z()};
    mix(xyz, sizeof xyz);
    const std::optional<VoxelBlock> block = volume.readBlock(c);
    EXPECT_TRUE(block.has_value());
    if (block) mix(&*block, sizeof(VoxelBlock));
  }
  return h;
}

synth::Generator roomGenerator(int frames, const std::string& noise = "none") {
  synth::SynthOptions so;
  so.frames = frames;
  so.noise = noise;
  return synth::Generator(so);
}

SlamOptions odometryOnly() {
  SlamOptions o;
  o.backend.enabled = false;
  return o;
}

}  // namespace

TEST(SlamFacade, RejectedFrameLeavesTheTsdfBitIdentical) {
  // The health check rejects every estimate (no residual is that small) and recovery cannot help (its candidates
  // face the same check), while the tracker's own inlier gate accepts: before estimate/commit were apart, the
  // tracker fused such a frame before the check ran.
  const synth::Generator gen = roomGenerator(6);
  SlamOptions o = odometryOnly();
  o.tracker.robust.health.max_rmse = 1e-9;
  Slam slam(gen.sensor(), o);
  const FrameResult first = slam.process(gen.render(0));
  EXPECT_TRUE(first.committed);
  ASSERT_NE(slam.mapper(), nullptr);
  const std::uint64_t digest = volumeDigest(slam.mapper()->volume());
  const int integrated = slam.mapper()->volume().integratedFrames();
  for (int k = 1; k < 6; ++k) {
    const FrameResult r = slam.process(gen.render(k));
    EXPECT_FALSE(r.tracked) << k;
    EXPECT_FALSE(r.committed) << k;
    EXPECT_EQ(volumeDigest(slam.mapper()->volume()), digest) << "frame " << k << " reached the map";
    EXPECT_EQ(slam.mapper()->volume().integratedFrames(), integrated);
  }
}

TEST(SlamFacade, BlankFrameIsRejectedNotFusedAndTrackingGoesOn) {
  const synth::Generator gen = roomGenerator(12);
  Slam slam(gen.sensor(), odometryOnly());
  for (int k = 0; k < 6; ++k) EXPECT_TRUE(slam.process(gen.render(k)).tracked) << k;
  const std::uint64_t digest = volumeDigest(slam.mapper()->volume());
  RgbdFrame blank = gen.render(6);
  blank.depth.fill(0.0f);
  const FrameResult r = slam.process(std::move(blank));
  EXPECT_FALSE(r.tracked);
  EXPECT_FALSE(r.committed);
  EXPECT_TRUE(r.T_world_cam.matrix().allFinite());
  EXPECT_EQ(volumeDigest(slam.mapper()->volume()), digest);
  Trajectory estimate, truth;
  for (int k = 7; k < 12; ++k) {
    const FrameResult f = slam.process(gen.render(k));
    EXPECT_TRUE(f.tracked) << k;
    estimate.push_back({f.timestamp, f.T_world_cam});
    // The tracker's world is the first camera.
    truth.push_back({f.timestamp, gen.groundTruth()[0].T_world_cam.inverse() * gen.groundTruth()[k].T_world_cam});
  }
  // Noiseless frames after the gap track to within a few millimetres.
  for (std::size_t i = 0; i < estimate.size(); ++i)
    EXPECT_LT((estimate[i].T_world_cam.translation() - truth[i].T_world_cam.translation()).norm(), 0.01) << i;
}

TEST(SlamFacade, SamePosesAsTheRunCommand) {
  RunOptions run;
  run.dataset = "synthetic:room:handheld";
  run.synthetic_frames = 12;
  run.quiet = true;
  run.backend.enabled = false;
  run.tracker.mapping.render_views = 0;
  run.out = test::tempDir().string();
  const RunSummary summary = runOdometry(run);
  ASSERT_EQ(summary.trajectory.size(), 12u);

  nlohmann::json report;
  const std::unique_ptr<FrameSource> source = openFrameSource(run, report);  // the frames `run` reads
  Slam slam(source->sensor(), slamOptions(run));
  for (std::size_t k = 0; k < 12; ++k) slam.process(source->load(k));
  const SlamResult& result = slam.finish();
  ASSERT_EQ(result.trajectory.size(), 12u);
  for (std::size_t i = 0; i < 12; ++i) {
    EXPECT_DOUBLE_EQ(result.trajectory[i].timestamp, summary.trajectory[i].timestamp);
    EXPECT_LT((result.trajectory[i].T_world_cam.translation() - summary.trajectory[i].T_world_cam.translation()).norm(),
              1e-6)
        << i;
  }
  EXPECT_FALSE(slam.mesh().vertices.empty());
  EXPECT_THROW(slam.process(source->load(0)), Error);  // after finish()
}

TEST(SlamFacade, ResetStartsANewWorld) {
  const synth::Generator gen = roomGenerator(8);
  Slam slam(gen.sensor(), odometryOnly());
  for (int k = 0; k < 4; ++k) slam.process(gen.render(k));
  slam.reset();
  EXPECT_TRUE(slam.odometry().empty());
  const FrameResult r = slam.process(gen.render(5));
  EXPECT_TRUE(r.T_world_cam.isApprox(Eigen::Isometry3d::Identity()));  // the first frame defines the world
  EXPECT_EQ(r.index, 0u);
}

TEST(SlamFacade, BadFramesAreErrors) {
  const synth::Generator gen = roomGenerator(3);
  Slam slam(gen.sensor(), odometryOnly());
  slam.process(gen.render(1));
  EXPECT_NE(test::errorOf([&] { slam.process(gen.render(0)); }).find("not after"), std::string::npos);
  RgbdFrame small = gen.render(2);
  small.depth = DepthImage(10, 10);
  EXPECT_NE(test::errorOf([&] { slam.process(small); }).find("10x10"), std::string::npos);
}

TEST(SlamFacade, MaskingReEstimatesWithTheTsdfTracker) {
  // --mask-moving with the default tracker: pass 2 runs (the tracker estimates without side effects), it is not
  // silently one pass.
  synth::SynthOptions so;
  so.scene = "room-mover";
  so.frames = 10;
  so.noise = "none";
  const synth::Generator gen(so);
  SlamOptions o = odometryOnly();
  o.tracker.mask_moving = true;
  Slam slam(gen.sensor(), o);
  for (int k = 0; k < 10; ++k) slam.process(gen.render(k));
  ASSERT_NE(slam.masking(), nullptr);
  EXPECT_FALSE(slam.masking()->singlePass());
  EXPECT_GT(slam.masking()->retrackedFrames(), 0u);
  EXPECT_GT(slam.masking()->maskedPixels(), 0u);
}

namespace {

/// The photogeometric tracker's poses over `frames` frames of the room, each frame's colour mirrored left to right
/// when `mirror_colour` (the same scene, every landmark paired with another pixel's colour).
std::vector<Eigen::Isometry3d> photogeometricPoses(bool colour_registered, bool mirror_colour, bool* off,
                                                   const std::string& tracker = "icp-photogeo-kdtree") {
  const synth::Generator gen = roomGenerator(5);
  SensorConfig sensor = gen.sensor();
  sensor.colour_registered = colour_registered;
  SlamOptions o = odometryOnly();
  o.tracker.name = tracker;
  Slam slam(sensor, o);
  *off = slam.photometricDisabled();
  std::vector<Eigen::Isometry3d> poses;
  for (int k = 0; k < 5; ++k) {
    RgbdFrame frame = gen.render(k);
    if (mirror_colour) {
      const ColourImage original = frame.colour;
      for (int v = 0; v < original.height(); ++v)
        for (int u = 0; u < original.width(); ++u) frame.colour(u, v) = original(original.width() - 1 - u, v);
    }
    poses.push_back(slam.process(std::move(frame)).T_world_cam);
  }
  return poses;
}

}  // namespace

TEST(SlamFacade, UnregisteredColourIsNotMatchedByThePhotogeometricTracker) {
  // colour_registered: false (7-Scenes): seed 000's 6-D search would pair landmarks by colour taken from another
  // camera, so the photogeometric tracker matches in 3-D, like the tsdf tracker drops its photometric term.
  bool off = false;
  const std::vector<Eigen::Isometry3d> as_is = photogeometricPoses(false, false, &off);
  EXPECT_TRUE(off);
  const std::vector<Eigen::Isometry3d> mirrored = photogeometricPoses(false, true, &off);
  ASSERT_EQ(as_is.size(), mirrored.size());
  for (std::size_t k = 0; k < as_is.size(); ++k)
    EXPECT_TRUE(as_is[k].matrix() == mirrored[k].matrix()) << "frame " << k << " depends on the colour";
  // Registered colour is matched: mirroring it moves the poses.
  const std::vector<Eigen::Isometry3d> registered = photogeometricPoses(true, false, &off);
  EXPECT_FALSE(off);
  const std::vector<Eigen::Isometry3d> registered_mirrored = photogeometricPoses(true, true, &off);
  bool any_differs = false;
  for (std::size_t k = 1; k < registered.size(); ++k)
    any_differs = any_differs || !(registered[k].matrix() == registered_mirrored[k].matrix());
  EXPECT_TRUE(any_differs);
  // The tsdf tracker's photometric term follows the same flag.
  const std::vector<Eigen::Isometry3d> tsdf = photogeometricPoses(false, false, &off, "tsdf");
  EXPECT_TRUE(off);
  const std::vector<Eigen::Isometry3d> tsdf_mirrored = photogeometricPoses(false, true, &off, "tsdf");
  for (std::size_t k = 0; k < tsdf.size(); ++k)
    EXPECT_TRUE(tsdf[k].matrix() == tsdf_mirrored[k].matrix()) << "tsdf frame " << k << " depends on the colour";
}

TEST(TrackerRegistry, OneListNamesDescriptionsNoAliases) {
  std::set<std::string> names;
  for (const TrackerEntry& e : trackerRegistry()) {
    EXPECT_TRUE(names.insert(e.name).second) << "duplicate " << e.name;
    EXPECT_FALSE(e.description.empty()) << e.name;
    TrackerConfig c;
    c.name = e.name;
    EXPECT_EQ(makeTracker(c, sensorPreset("tum_fr1").camera)->name(), e.name);
  }
  EXPECT_EQ(trackerRegistry().front().name, TrackerConfig{}.name);  // the default first
  EXPECT_EQ(trackerNames().size(), trackerRegistry().size());
  TrackerConfig alias;
  alias.name = "kinfu";
  EXPECT_NE(test::errorOf([&] { makeTracker(alias, sensorPreset("tum_fr1").camera); }).find("unknown tracker"),
            std::string::npos);
}

TEST(SlamFacade, TsdfTrackerUsesTheKalmanOptions) {
  // tracker.robust.kalman.* reach the tsdf tracker's motion prior: a filter that trusts its measurements fully
  // and one that barely does predict differently, so the ICP starts (and, with a fixed iteration budget, ends)
  // elsewhere. Before, the tsdf tracker built its Kalman filter with the defaults whatever the configuration.
  synth::SynthOptions so;
  so.trajectory = "fast-rotation";
  so.frames = 8;
  const synth::Generator gen(so);
  auto run = [&](double measurement_sigma_deg) {
    TrackerConfig c;
    c.motion_model = MotionModelKind::Kalman;
    c.robust.kalman.measurement_sigma_rotation_deg = measurement_sigma_deg;
    c.robust.kalman.measurement_sigma_translation = measurement_sigma_deg / 50.0;
    auto tracker = makeTracker(c, gen.sensor().camera);
    Eigen::Isometry3d last = Eigen::Isometry3d::Identity();
    for (int k = 0; k < 8; ++k) last = trackAndCommit(*tracker, gen.render(k)).T_world_cam;
    return last;
  };
  const Eigen::Isometry3d a = run(0.01), b = run(20.0);
  EXPECT_GT((a.translation() - b.translation()).norm() + (a.linear() - b.linear()).norm(), 1e-9);
}

TEST(SlamFacade, MaskingRelocaliseKeepsTheMoverOut) {
  // relocalise() hands the inner tracker the masked frame, as commit() does: a frame-to-frame tracker's
  // reference must not hold the mover.
  struct Recorder final : Tracker {
    std::string name() const override { return "recorder"; }
    TrackingResult track(const RgbdFrame&) override { return {}; }
    bool relocalise(const RgbdFrame& frame, const Eigen::Isometry3d&) override {
      std::size_t zeros = 0;
      for (std::size_t i = 0; i < frame.depth.size(); ++i) zeros += frame.depth[i] == 0.0f;
      *zeros_seen = zeros;
      return true;
    }
    std::unique_ptr<Tracker> clone() const override { return std::make_unique<Recorder>(*this); }
    // Shared with the clones: MaskingTracker replaces its inner tracker by a copy when it re-estimates (a raw
    // pointer to the first one dangled; ThreadSanitizer found the use after free).
    std::shared_ptr<std::size_t> zeros_seen = std::make_shared<std::size_t>(0);
  };
  synth::SynthOptions so;
  so.scene = "room-mover";
  so.frames = 10;
  so.noise = "none";
  const synth::Generator gen(so);
  auto inner = std::make_unique<Recorder>();
  const std::shared_ptr<std::size_t> zeros_seen = inner->zeros_seen;
  MotionMaskOptions mo;
  MaskingTracker masking(std::move(inner), gen.sensor().camera, mo);
  std::size_t masked_before = 0;
  for (int k = 0; k < 10; ++k) {
    const RgbdFrame f = gen.render(k);
    masking.track(f);
    std::size_t zeros = 0;
    for (std::size_t i = 0; i < f.depth.size(); ++i) zeros += f.depth[i] == 0.0f;
    masking.relocalise(f, gen.groundTruth()[k].T_world_cam);
    EXPECT_GE(*zeros_seen, zeros);
    masked_before = std::max(masked_before, *zeros_seen - zeros);
    masking.commit(std::make_shared<const RgbdFrame>(f), gen.groundTruth()[k].T_world_cam, CommitKind::Tracked);
  }
  // The recorder's identity poses make the true motion look like a mover; either way, some pixels were masked.
  EXPECT_GT(masked_before, 0u) << "relocalise passed the unmasked frame through";
}

namespace {

/// The default stack, odometry only, on every `stride`-th frame of tum_fr1_rpy_100: the ATE (m) and the frames not
/// tracked; nullopt without the data.
std::optional<double> rpyAteAtStride(std::size_t stride, std::size_t& failures) {
  const std::string folder = test::dataPath("tum_fr1_rpy_100");
  if (folder.empty()) return std::nullopt;
  TumFrameSource source(folder);
  EXPECT_TRUE(source.groundTruth().has_value());
  Slam slam(source.sensor(), odometryOnly());
  failures = 0;
  for (std::size_t i = 0; i < source.size(); i += stride) failures += !slam.process(source.load(i)).tracked;
  const SlamResult& result = slam.finish();
  const AteResult ate = computeAte(*source.groundTruth(), result.trajectory);
  std::cout << "every " << stride << "th frame: ATE " << ate.error.rmse << " m over " << ate.pairs << " frames, "
            << failures << " not tracked\n";
  return ate.error.rmse;
}

}  // namespace

TEST(SlamFacade, SurvivesFastMotionOnRealData) {
  // TUM fr1/rpy at every 4th frame (~7.5 Hz, up to ~13 deg between frames, the camera reversing): the default
  // stack must find the motion before it commits. Before the judge doubted fast motion, the default ended at
  // ATE 0.54 m here (frames accepted in a wrong basin, then fused); now 0.018 m (full rate: 0.017 m).
  std::size_t failures = 0;
  const std::optional<double> ate = rpyAteAtStride(4, failures);
  if (!ate) GTEST_SKIP() << "../shared/data/tum_fr1_rpy_100 is absent";
  EXPECT_EQ(failures, 0u);
  EXPECT_LT(*ate, 0.03);
}

TEST(SlamFacade, SurvivesFasterMotionOnRealData) {
  // TUM fr1/rpy at every 6th frame (5 Hz, 8-19 deg between frames). On the third frame the motion prior (the
  // recovered second frame's, no velocity yet) led ICP into a wrong basin 12 deg off, with as many inliers as the
  // features' right pose but a 7x larger rmse; chosen by inliers alone it stood, and the run ended at ATE 0.76 m
  // with 8 frames lost. With the tighter alignment preferred (recovery.tighter_rmse_factor): 0.013 m.
  // Every 7th frame (4.3 Hz, 15-20 deg): the relocalisers' candidates are ~5 cm off in translation there, and the
  // verification's 5 cm bound (recovery.max_refinement_translation) rejected the right ones: 7 frames lost, ATE
  // 0.31 m; with 10 cm none (at every 6th frame the 2 lost frames go too). Every 8th frame (12-23 deg): no lost
  // frame but 0.25 m, until "no motion" was bounded too and a 5x tighter fit could win with 0.85 of the inliers.
  // Every 9th and 10th frame (3-3.3 Hz, up to 27 deg between frames; the bar for every 4th frame, 0.05 m):
  // there the candidates are also 2-3.5 deg off in rotation, and the verification's 3 deg bound
  // (recovery.max_refinement_rotation_deg) rejected the features' right pose on the 9th frame of every 10th, so a
  // wrong basin 0.44 m off stood: ATE 0.148 m (AVX-512 and scalar paths); with 4 deg 0.030-0.032 m.
  const std::pair<std::size_t, double> strides[] = {{6, 0.03}, {7, 0.03}, {8, 0.03}, {9, 0.05}, {10, 0.05}};
  for (const auto& [stride, bound] : strides) {
    std::size_t failures = 0;
    const std::optional<double> ate = rpyAteAtStride(stride, failures);
    if (!ate) GTEST_SKIP() << "../shared/data/tum_fr1_rpy_100 is absent";
    EXPECT_EQ(failures, 0u) << "every " << stride << "th frame";
    EXPECT_LT(*ate, bound) << "every " << stride << "th frame";
  }
}

namespace {

/// Runs the synthetic room through the facade with the back-end (sync) and returns the final trajectory's ATE.
/// With track_submap it also checks, frame by frame, that the tracker ray-casts the open sub-map and that each
/// frame is fused there exactly once (the sub-map's integration count grows by one per frame, from the seeds).
double syntheticRunAte(bool track_submap, int frames, std::size_t* submaps_out) {
  const synth::Generator gen = roomGenerator(frames);
  SlamOptions o;
  o.backend.enabled = true;
  o.backend.sync = true;
  o.backend.track_submap = track_submap;
  o.backend.submap_translation = 0.04;  // several sub-maps in a short run
  o.backend.submap_seed_frames = 2;
  Slam slam(gen.sensor(), o);
  EXPECT_EQ(slam.tracksSubmap(), track_submap);
  const TsdfVolume* last_volume = nullptr;
  int count_at_start = 0, frames_in_submap = 0;
  for (int k = 0; k < frames; ++k) {
    const FrameResult r = slam.process(gen.render(k));
    EXPECT_TRUE(r.committed) << k;
    const TsdfVolume& v = slam.mapper()->volume();
    if (!track_submap) {
      EXPECT_EQ(v.integratedFrames(), k + 1);
      continue;
    }
    if (&v != last_volume) {  // a sub-map started on this frame: its seeds, then this frame
      EXPECT_EQ(v.integratedFrames(), (k == 0 ? 0 : std::min(k, 2)) + 1) << k;
      count_at_start = v.integratedFrames() - 1;
      frames_in_submap = 0;
      last_volume = &v;
    }
    ++frames_in_submap;
    EXPECT_EQ(v.integratedFrames(), count_at_start + frames_in_submap) << "frame " << k << " fused more than once";
  }
  const SlamResult& result = slam.finish();
  EXPECT_TRUE(result.backend.has_value());
  if (submaps_out) *submaps_out = result.backend ? result.backend->submaps : 0;
  EXPECT_FALSE(slam.mesh().vertices.empty());
  Trajectory truth;
  for (int k = 0; k < frames; ++k) truth.push_back(gen.groundTruth()[k]);
  return computeAte(truth, result.trajectory).error.rmse;
}

}  // namespace

TEST(SlamFacade, TrackSubmapFusesEachFrameOnceAndTracksAsWell) {
  // Issue 12.2: the tracker's model is the back-end's open sub-map, seeded at each start. On the noiseless room it
  // must track about as well as with its own world volume (measured: both under 2 mm; bound 3 mm and 2x + 1 mm).
  std::size_t submaps = 0;
  const double world = syntheticRunAte(false, 24, nullptr);
  const double sub = syntheticRunAte(true, 24, &submaps);
  EXPECT_GE(submaps, 2u) << "the run must cross a sub-map boundary";
  EXPECT_LT(world, 0.003);
  EXPECT_LT(sub, 0.003);
  EXPECT_LT(sub, 2.0 * world + 0.001);
  std::cout << "synthetic room ATE: world volume " << world << " m, open sub-map " << sub << " m (" << submaps
            << " sub-maps)\n";
}

TEST(SlamFacade, SubmapFusedWithTheTrackerGivesTheSameTrajectoryAndMap) {
  // Issue 17 (the back-end's cost): the tracker fuses each frame into the open sub-map in its own pass (the sub-map
  // on the world grid) instead of the back-end integrating it again. The trajectory must be the same bit for bit
  // (registrations use the frames; the synchronous back-end, whose runs are deterministic), and the map the same
  // surface. The threaded back-end, whose fusion thread then idles, must agree to float reassociation.
  const int frames = 24;
  const synth::Generator gen = roomGenerator(frames);
  struct Run {
    Trajectory trajectory;
    TriangleMesh mesh;
    std::size_t submaps = 0;
  };
  const auto run = [&](bool with_tracker, bool sync) {
    SlamOptions o;
    o.backend.enabled = true;
    o.backend.sync = sync;
    o.backend.submap_translation = 0.04;
    o.backend.fuse_with_tracker = with_tracker;
    Slam slam(gen.sensor(), o);
    EXPECT_EQ(slam.fusesSubmapWithTracker(), with_tracker);
    for (int k = 0; k < frames; ++k) EXPECT_TRUE(slam.process(gen.render(k)).committed) << k;
    const SlamResult& result = slam.finish();
    Run r;
    r.trajectory = result.trajectory;
    r.submaps = result.backend ? result.backend->submaps : 0;
    r.mesh = slam.mesh();
    return r;
  };
  const Run twin = run(true, true), separate = run(false, true), threaded = run(true, false);
  EXPECT_GE(twin.submaps, 2u) << "the run must cross a sub-map boundary";
  EXPECT_EQ(twin.submaps, separate.submaps);
  ASSERT_EQ(twin.trajectory.size(), separate.trajectory.size());
  for (std::size_t k = 0; k < twin.trajectory.size(); ++k)
    EXPECT_TRUE(twin.trajectory[k].T_world_cam.matrix() == separate.trajectory[k].T_world_cam.matrix()) << k;
  ASSERT_EQ(threaded.trajectory.size(), twin.trajectory.size());
  EXPECT_EQ(threaded.submaps, twin.submaps);
  for (std::size_t k = 0; k < twin.trajectory.size(); ++k)
    EXPECT_LT((threaded.trajectory[k].T_world_cam.translation() - twin.trajectory[k].T_world_cam.translation()).norm(),
              1e-4)
        << k;
  // The same surface on two grids (the world's and each sub-map's own): vertex counts within 5 %, and every vertex
  // of one within a voxel (1 cm) of a vertex of the other.
  ASSERT_GT(separate.mesh.vertices.size(), 1000u);
  const double ratio = double(twin.mesh.vertices.size()) / double(separate.mesh.vertices.size());
  EXPECT_NEAR(ratio, 1.0, 0.05);
  const float cell = 0.01f;
  std::set<std::array<int, 3>> occupied;
  for (const Eigen::Vector3f& v : separate.mesh.vertices)
    occupied.insert({int(std::floor(v.x() / cell)), int(std::floor(v.y() / cell)), int(std::floor(v.z() / cell))});
  std::size_t far = 0;
  for (const Eigen::Vector3f& v : twin.mesh.vertices) {
    const std::array<int, 3> c{int(std::floor(v.x() / cell)), int(std::floor(v.y() / cell)), int(std::floor(v.z() / cell))};
    bool near = false;
    for (int dz = -1; dz <= 1 && !near; ++dz)
      for (int dy = -1; dy <= 1 && !near; ++dy)
        for (int dx = -1; dx <= 1 && !near; ++dx) near = occupied.count({c[0] + dx, c[1] + dy, c[2] + dz}) > 0;
    far += !near;
  }
  EXPECT_LT(double(far), 0.01 * double(twin.mesh.vertices.size())) << far << " vertices away from the other map";
}

TEST(SlamFacade, ReleasingTheTrackerMapKeepsTheBackendsMapAndEndsTheFrameLoop) {
  // Issue 13 (bounded memory): `rgbdslam run` writes the tracker's world volume and lets go of it before the
  // back-end builds its map, so the two are never in memory together. The back-end's result must not change.
  const synth::Generator gen = roomGenerator(24);
  SlamOptions o;
  o.backend.enabled = true;
  o.backend.sync = true;
  o.backend.submap_translation = 0.04;  // several sub-maps in a short run
  auto finishRun = [&](bool release) {
    auto slam = std::make_unique<Slam>(gen.sensor(), o);
    for (int k = 0; k < 24; ++k) slam->process(gen.render(k));
    EXPECT_GT(slam->mapper()->volume().stats().active_blocks, 0u);
    if (release) {
      slam->releaseTrackerMap();
      EXPECT_EQ(slam->mapper()->volume().stats().active_blocks, 0u);
      EXPECT_TRUE(slam->mesh().vertices.empty());  // nothing to show until the back-end's map exists
      EXPECT_THROW(slam->process(gen.render(0)), Error);
    }
    slam->finish();
    return slam;
  };
  const auto kept = finishRun(false), released = finishRun(true);
  const SlamResult &a = kept->finish(), &b = released->finish();
  ASSERT_TRUE(a.backend && b.backend);
  ASSERT_GE(a.backend->submaps, 2u);
  ASSERT_EQ(a.trajectory.size(), b.trajectory.size());
  for (std::size_t i = 0; i < a.trajectory.size(); ++i)
    EXPECT_TRUE(a.trajectory[i].T_world_cam.isApprox(b.trajectory[i].T_world_cam, 1e-12)) << i;
  // The fused map is not held as a mesh; mapMesh() extracts it, and mesh() is that map.
  ASSERT_TRUE(b.backend->fused_volume);
  EXPECT_TRUE(b.backend->mesh.vertices.empty());
  const TriangleMesh mesh = released->mesh();
  EXPECT_GT(mesh.vertices.size(), 1000u);
  EXPECT_EQ(mesh.vertices.size(), kept->mesh().vertices.size());
  EXPECT_EQ(mesh.vertices.size(), b.backend->mapMesh().vertices.size());
}
