// Kernel benchmarks of the projective tracker on a real VGA frame pair (TUM fr1/xyz) when ../shared/data is
// present, else on the analytic test scene. Run with --benchmark_repetitions=5 for medians; the
// "_stride2" variant is the in-process baseline ratio for subsampling the finest level.
// The */path: variants force each SIMD path in-process (0 scalar, 1 sse4, 2 avx2, 3 avx512; a CPU without the
// asked-for set runs its best lower one; the context line "simd" says what the CPU has).
#include <benchmark/benchmark.h>

#include <filesystem>

#include "rgbdslam/core/simd.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/odometry/depth_contours.h"
#include "rgbdslam/odometry/distance_map.h"
#include "rgbdslam/odometry/features.h"
#include "rgbdslam/odometry/projective_icp.h"
#include "scene_fixture.h"

using namespace rgbdslam;

namespace {

struct Pair {
  PinholeCamera camera;
  DepthImage depth0, depth1;
};

const Pair& framePair() {
  static const Pair pair = [] {
    Pair p;
    const std::string folder = std::string(RGBDSLAM_DATA_DIR) + "/tum_fr1_xyz_pair";
    if (std::filesystem::exists(folder)) {
      const TumDataset dataset(folder);
      const UndistortMap map = makeUndistortMap(dataset.sensor().camera);
      p.camera = dataset.sensor().camera.ideal();
      p.depth0 = undistortDepth(dataset.load(0).depth, map);
      p.depth1 = undistortDepth(dataset.load(1).depth, map);
    } else {
      p.camera = test::testCamera().scaled(2.0);
      p.depth0 = test::renderPlanes(p.camera, Eigen::Isometry3d::Identity(), test::boxRoom(), test::kCubeCentre, test::kCubeHalf);
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.translation() << 0.02, 0.0, 0.01;
      p.depth1 = test::renderPlanes(p.camera, T, test::boxRoom(), test::kCubeCentre, test::kCubeHalf);
    }
    return p;
  }();
  return pair;
}

void BM_BuildFramePyramid(benchmark::State& state) {
  const Pair& p = framePair();
  PyramidOptions options;
  options.bilateral.radius = int(state.range(0));
  for (auto _ : state) benchmark::DoNotOptimize(buildFramePyramid(p.depth0, p.camera, options));
}
BENCHMARK(BM_BuildFramePyramid)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

constexpr simd::Path kPaths[] = {simd::Path::Scalar, simd::Path::Sse4, simd::Path::Avx2, simd::Path::Avx512};

/// The default pyramid (radius-1 bilateral with the clipping folded in) on each SIMD path.
void BM_BuildFramePyramidPath(benchmark::State& state) {
  const Pair& p = framePair();
  simd::setPath(kPaths[state.range(0)]);
  for (auto _ : state) benchmark::DoNotOptimize(buildFramePyramid(p.depth0, p.camera, {}));
  simd::setPath(simd::Path::Auto);
}
BENCHMARK(BM_BuildFramePyramidPath)->DenseRange(0, 3)->Unit(benchmark::kMillisecond);

/// The grid's distance map of the frame's depth edges (a 5 cm step between neighbours), on each path.
void BM_DistanceMapPath(benchmark::State& state) {
  const Pair& p = framePair();
  Image<std::uint8_t> edges(p.depth0.width(), p.depth0.height(), 0);
  for (int v = 0; v < edges.height(); ++v)
    for (int u = 1; u < edges.width(); ++u)
      edges(u, v) = std::abs(p.depth0(u, v) - p.depth0(u - 1, v)) > 0.05f;
  simd::setPath(kPaths[state.range(0)]);
  for (auto _ : state) benchmark::DoNotOptimize(computeDistanceMap(edges));
  simd::setPath(simd::Path::Auto);
}
BENCHMARK(BM_DistanceMapPath)->DenseRange(0, 3)->Unit(benchmark::kMillisecond);

/// The grid's depth contours of the frame (Sobel step, linking, samples; seed 001 Sect. 3.2), on each path (the
/// Sobel step is the vector kernel; path 0, scalar, is its plain per-pixel body).
void BM_DepthContoursPath(benchmark::State& state) {
  const Pair& p = framePair();
  simd::setPath(kPaths[state.range(0)]);
  for (auto _ : state) benchmark::DoNotOptimize(extractDepthContours(p.depth0, p.camera, {}));
  simd::setPath(simd::Path::Auto);
}
BENCHMARK(BM_DepthContoursPath)->DenseRange(0, 3)->Unit(benchmark::kMillisecond);

void BM_ProjectiveIcp(benchmark::State& state) {
  const Pair& p = framePair();
  const FramePyramid ref = buildFramePyramid(p.depth0, p.camera, {});
  const FramePyramid cur = buildFramePyramid(p.depth1, p.camera, {});
  ProjectiveIcpOptions options;
  options.finest_level_stride = int(state.range(0));
  int iterations = 0;
  for (auto _ : state) {
    const IcpResult r = alignProjectivePointToPlane(cur, ref, Eigen::Isometry3d::Identity(), options);
    iterations += r.iterations;
    benchmark::DoNotOptimize(r);
  }
  state.counters["gn_steps"] = benchmark::Counter(iterations, benchmark::Counter::kAvgIterations);
}
BENCHMARK(BM_ProjectiveIcp)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

/// ORB features of the pair as the recovery extracts them (2x the keypoints, the widened ratio test); empty
/// without ../shared/data.
const std::pair<FeatureFrame, FeatureFrame>& orbPair() {
  static const std::pair<FeatureFrame, FeatureFrame> pair = [] {
    std::pair<FeatureFrame, FeatureFrame> f;
    const std::string folder = std::string(RGBDSLAM_DATA_DIR) + "/tum_fr1_xyz_pair";
    if (!std::filesystem::exists(folder)) return f;
    const TumDataset dataset(folder);
    FeatureOptions o;
    o.max_features = 2000;
    f.first = extractFeatures(dataset.load(1), dataset.sensor().camera, o);
    f.second = extractFeatures(dataset.load(0), dataset.sensor().camera, o);
    return f;
  }();
  return pair;
}

/// ORB extraction of one frame as the recovery runs it (2000 keypoints, depth attached).
void BM_ExtractOrbFeatures(benchmark::State& state) {
  const std::string folder = std::string(RGBDSLAM_DATA_DIR) + "/tum_fr1_xyz_pair";
  if (!std::filesystem::exists(folder)) {
    state.SkipWithError("needs ../shared/data/tum_fr1_xyz_pair");
    return;
  }
  const TumDataset dataset(folder);
  const RgbdFrame frame = dataset.load(0);
  FeatureOptions o;
  o.max_features = 2000;
  for (auto _ : state) benchmark::DoNotOptimize(extractFeatures(frame, dataset.sensor().camera, o));
}
BENCHMARK(BM_ExtractOrbFeatures)->Unit(benchmark::kMillisecond);

/// Matching ORB descriptors (cross check, ratio 0.9) with the Hamming kernel (0) and with its twin, OpenCV's
/// BFMatcher (1): the in-process baseline.
void BM_MatchOrbFeatures(benchmark::State& state) {
  const auto& [current, reference] = orbPair();
  if (current.size() == 0) {
    state.SkipWithError("needs ../shared/data/tum_fr1_xyz_pair");
    return;
  }
  FeatureOptions o;
  o.ratio = 0.9;
  for (auto _ : state)
    benchmark::DoNotOptimize(state.range(0) == 0 ? matchFeatures(current, reference, o)
                                                 : matchFeaturesBruteForce(current, reference, o));
  state.counters["descriptors"] = double(current.size() + reference.size());
}
BENCHMARK(BM_MatchOrbFeatures)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  benchmark::AddCustomContext("simd", simd::simdReport().dump());
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
