// Kernel benchmarks of the frame-to-model tracker's per-frame stages on real data (TUM fr1/rpy, the first 40
// frames fused at the poses the `tsdf` tracker found): ray-casting the model (with and without the depth hint,
// the in-process baseline), fusing a frame, and aligning the next frame against the model.
// Run with --benchmark_repetitions=5 --benchmark_report_aggregates_only=true for medians.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <memory>

#include "rgbdslam/io/dataset.h"
#include "rgbdslam/mapping/tsdf_volume.h"
#include "rgbdslam/odometry/frame_to_model.h"
#include "rgbdslam/odometry/tracker.h"
#include "rgbdslam/core/camera.h"
#include "rgbdslam/preprocess/colour.h"

using namespace rgbdslam;

namespace {

constexpr int kFusedFrames = 40;

struct Scene {
  bool ok = false;
  PinholeCamera camera;
  TrackerConfig config;
  std::unique_ptr<Tracker> tracker;
  RgbdFrame last, next;             ///< the last fused frame and the one after it
  Eigen::Isometry3d T_world_last = Eigen::Isometry3d::Identity();
  std::unique_ptr<TsdfVolume> volume;  ///< the fused frames, owned here so benchmarks may write to it
};

Scene& scene() {
  static Scene s = [] {
    Scene sc;
    const std::string folder = std::string(RGBDSLAM_DATA_DIR) + "/tum_fr1_rpy_100";
    if (!std::filesystem::exists(folder)) return sc;
    const TumDataset dataset(folder);
    const UndistortMap map = makeUndistortMap(dataset.sensor().camera);
    sc.camera = dataset.sensor().camera.ideal();
    sc.tracker = makeTracker(sc.config, sc.camera);
    sc.volume = std::make_unique<TsdfVolume>(sc.config.mapping.volume);
    for (int k = 0; k <= kFusedFrames; ++k) {
      RgbdFrame f = dataset.load(std::size_t(k));
      f.depth = undistortDepth(f.depth, map);
      f.colour = undistortColour(f.colour, map);
      if (k == kFusedFrames) {
        sc.next = std::move(f);
        break;
      }
      const TrackingResult r = trackAndCommit(*sc.tracker, f);
      sc.volume->integrate(f.depth, f.colour, sc.camera, r.T_world_cam);
      sc.T_world_last = r.T_world_cam;
      sc.last = std::move(f);
    }
    sc.ok = true;
    return sc;
  }();
  return s;
}

#define REQUIRE_SCENE(state)                                                        \
  Scene& sc = scene();                                                              \
  if (!sc.ok) {                                                                     \
    (state).SkipWithError("../shared/data/tum_fr1_rpy_100 is absent");             \
    return;                                                                         \
  }

/// Arg 0: the plain march from the range image's near end (the baseline); 1: rays start at the depth hint.
void BM_RaycastModel(benchmark::State& state) {
  REQUIRE_SCENE(state);
  const auto& f2m = dynamic_cast<const FrameToModelTracker&>(*sc.tracker);
  RaycastOptions ro;
  ro.normals = true;
  ro.max_normal_jump = sc.config.pyramid.max_depth_jump / float(sc.config.mapping.raycast_scale);
  ro.min_depth = sc.config.pyramid.min_depth;
  ro.max_depth = sc.config.mapping.raycast_max_depth;
  if (state.range(0) == 1) ro.depth_hint = &sc.last.depth;
  RaycastResult out;
  std::size_t hits = 0;
  for (auto _ : state) {
    sc.volume->raycastInto(f2m.modelCamera(), sc.T_world_last, ro, out);
    benchmark::ClobberMemory();
  }
  for (std::size_t i = 0; i < out.depth.size(); ++i) hits += out.depth[i] > 0.0f;
  state.counters["hits"] = double(hits);
  state.counters["active_blocks"] = double(sc.volume->stats().active_blocks);
}
BENCHMARK(BM_RaycastModel)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_IntegrateFrame(benchmark::State& state) {
  REQUIRE_SCENE(state);
  for (auto _ : state) sc.volume->integrate(sc.last.depth, sc.last.colour, sc.camera, sc.T_world_last);
}
BENCHMARK(BM_IntegrateFrame)->Unit(benchmark::kMillisecond)->UseRealTime();

/// The world volume and the back-end's open sub-map (the last 10 frames, on the world grid) both take the frame:
/// Arg 0, two integrations (the fusion thread's way, the in-process baseline); Arg 1, one pass with the sub-map as
/// the twin (backend.fuse_with_tracker).
void BM_IntegrateWorldAndSubmap(benchmark::State& state) {
  REQUIRE_SCENE(state);
  static const std::unique_ptr<TsdfVolume> owned = [&] {
    auto v = std::make_unique<TsdfVolume>(sc.config.mapping.volume);
    for (int k = 0; k < 10; ++k) v->integrate(sc.last.depth, sc.last.colour, sc.camera, sc.T_world_last);
    return v;
  }();
  TsdfVolume* submap = owned.get();
  const bool twin = state.range(0) == 1;
  for (auto _ : state) {
    if (twin) {
      sc.volume->integrate(sc.last.depth, sc.last.colour, sc.camera, sc.T_world_last, submap);
    } else {
      sc.volume->integrate(sc.last.depth, sc.last.colour, sc.camera, sc.T_world_last);
      submap->integrate(sc.last.depth, sc.last.colour, sc.camera, sc.T_world_last);
    }
  }
  state.SetLabel(twin ? "one pass, twin" : "two integrations");
}
BENCHMARK(BM_IntegrateWorldAndSubmap)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

/// The next frame's pyramid (with its luma for the photometric term) against the tracker's model prediction,
/// from the last pose (no motion prior), with the tracker's ICP options. Arg 0: those options; 1: the frame
/// levels paired at strides [2, 1, 1] (the in-process baseline before mapping.icp_strides).
void BM_TrackFrameAgainstModel(benchmark::State& state) {
  REQUIRE_SCENE(state);
  const auto& f2m = dynamic_cast<const FrameToModelTracker&>(*sc.tracker);
  FramePyramid current = buildFramePyramid(sc.next.depth, sc.camera, sc.config.pyramid);
  addIntensityPyramid(current, boxBlur3(greyImage(sc.next.colour)));
  ProjectiveIcpOptions icp = f2m.icpOptions();
  if (state.range(0) == 1) icp.level_strides = {2, 1, 1};
  int iterations = 0, runs = 0;
  for (auto _ : state) {
    const IcpResult r = alignProjectivePointToPlane(current, f2m.modelPyramid(), Eigen::Isometry3d::Identity(), icp);
    iterations += r.iterations;
    ++runs;
    benchmark::DoNotOptimize(r.T_target_source);
  }
  state.counters["iterations"] = double(iterations) / std::max(1, runs);
}
BENCHMARK(BM_TrackFrameAgainstModel)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

// Arg 1: vertex and normal maps only at the default tsdf tracker's ICP strides (mapping.icp_strides), into a
// reused pyramid, as the tracker builds them; arg 0: a full pyramid each time, the baseline in the same run.
void BM_BuildFramePyramid(benchmark::State& state) {
  REQUIRE_SCENE(state);
  const std::vector<int> strides = MappingOptions{}.icp_strides;
  FramePyramid reused;
  for (auto _ : state) {
    if (state.range(0) == 1) {
      buildFramePyramidInto(reused, sc.next.depth, sc.camera, sc.config.pyramid, strides);
      benchmark::DoNotOptimize(reused.levels.data());
    } else {
      benchmark::DoNotOptimize(buildFramePyramid(sc.next.depth, sc.camera, sc.config.pyramid));
    }
  }
}
BENCHMARK(BM_BuildFramePyramid)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
