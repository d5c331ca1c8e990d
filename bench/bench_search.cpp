// Nearest-neighbour search benchmarks (seed 000 Sect. 5.2, Table 1 / Fig. 9 shape): construction and 1-NN
// queries of every backend for N = 1024..16384 landmarks, |M| = |F| = N, |R| = sqrt(N), in 3-D and 6-D
// (alpha 0.8). Landmarks come from frames 0 and 1 of ../shared/data/tum_fr1_rpy_100 when present, else
// uniform random points. Brute force ("bf") is the in-process baseline. For medians:
//   bench_search --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <filesystem>
#include <string>

#include "rgbdslam/search/nearest_neighbour.h"
#include "test_search_frames.h"

using namespace rgbdslam;

namespace {

constexpr int kMaxLandmarks = 16384;

template <int D>
struct Landmarks {
  test::SearchPoints<D> fixed, moving;
};

template <int D>
const Landmarks<D>& landmarks() {
  static const Landmarks<D> data = [] {
    Landmarks<D> l;
    const std::string folder = std::string(RGBDSLAM_DATA_DIR) + "/tum_fr1_rpy_100";
    if (std::filesystem::exists(folder)) {
      const TumDataset dataset(folder);
      l.fixed = test::frameLandmarks<D>(dataset, 0, kMaxLandmarks, 0.8f, 1);  // shuffled: any prefix is a random subset
      l.moving = test::frameLandmarks<D>(dataset, 1, kMaxLandmarks, 0.8f, 2);
    } else {
      l.fixed = test::randomPoints<D>(kMaxLandmarks, 1);
      l.moving = test::randomPoints<D>(kMaxLandmarks, 2);
    }
    return l;
  }();
  return data;
}

template <int D>
std::span<const Eigen::Matrix<float, D, 1>> prefix(const test::SearchPoints<D>& points, int n) {
  return {points.data(), static_cast<std::size_t>(n)};
}

template <int D>
void construction(benchmark::State& state, const std::string& backend) {
  const int n = static_cast<int>(state.range(0));
  const auto fixed = prefix<D>(landmarks<D>().fixed, n);
  auto search = makeNearestNeighbourSearch<D>(backend);
  for (auto _ : state) {
    search->build(fixed);
    benchmark::ClobberMemory();
  }
}

template <int D>
void query(benchmark::State& state, const std::string& backend) {
  const int n = static_cast<int>(state.range(0));
  auto search = makeNearestNeighbourSearch<D>(backend);
  search->build(prefix<D>(landmarks<D>().fixed, n));
  const auto moving = prefix<D>(landmarks<D>().moving, n);
  std::vector<Neighbour> out;
  for (auto _ : state) {
    search->knn(moving, 1, out);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * n);
}

template <int D>
void registerAll() {
  for (const auto& backend : searchBackendNames()) {
    const std::string tag = "/" + backend + "/D" + std::to_string(D);
    benchmark::RegisterBenchmark(("build" + tag).c_str(), construction<D>, backend)
        ->RangeMultiplier(2)->Range(1024, kMaxLandmarks)->Unit(benchmark::kMillisecond)->UseRealTime();
    benchmark::RegisterBenchmark(("query" + tag).c_str(), query<D>, backend)
        ->RangeMultiplier(2)->Range(1024, kMaxLandmarks)->Unit(benchmark::kMillisecond)->UseRealTime();
  }
}

}  // namespace

int main(int argc, char** argv) {
  registerAll<3>();
  registerAll<6>();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
