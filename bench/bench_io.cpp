// Benchmarks of reading a frame's images (the reader thread's work, issue 13): the PNG decoder with each zlib
// inflater this build has (libdeflate, the in-process baseline, and ISA-L), and the whole readColour / readDepth
// (file read, checks, decode, conversion) of one TUM fr1/rpy frame.
// Run with --benchmark_repetitions=5 --benchmark_report_aggregates_only=true for medians.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <string>

#include "io/png_inflate.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/io/image_io.h"

using namespace rgbdslam;

namespace {

const std::string kFolder = std::string(RGBDSLAM_DATA_DIR) + "/tum_fr1_rpy_100";

/// The first frame's colour (kind 0) or depth (kind 1) PNG, empty without the data.
std::string framePath(int kind) {
  const std::filesystem::path dir = std::filesystem::path(kFolder) / (kind == 0 ? "rgb" : "depth");
  if (!std::filesystem::exists(dir)) return {};
  std::string first;
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    if (first.empty() || entry.path().string() < first) first = entry.path().string();
  return first;
}

void BM_PngDecode(benchmark::State& state) {
  const std::string path = framePath(int(state.range(0)));
  const auto inflater = png::Inflater(state.range(1));
  if (path.empty()) return state.SkipWithError("no ../shared/data/tum_fr1_rpy_100");
  bool built = false;
  for (const png::Inflater i : png::inflaters()) built = built || i == inflater;
  if (!built) return state.SkipWithError("this build has no such inflater");
  const std::string bytes = readFileBytes(path);
  for (auto _ : state) {
    auto pixels = png::decode(bytes, std::uint64_t(1) << 30, inflater);
    if (!pixels) return state.SkipWithError("the fast PNG path declined the file");
    benchmark::DoNotOptimize(pixels->data);
  }
  state.SetLabel(std::string(state.range(0) == 0 ? "colour " : "depth ") + png::inflaterName(inflater));
}
BENCHMARK(BM_PngDecode)
    ->ArgsProduct({{0, 1}, {int(png::Inflater::kLibdeflate), int(png::Inflater::kIsal)}})
    ->Unit(benchmark::kMillisecond);

void BM_ReadColour(benchmark::State& state) {
  const std::string path = framePath(0);
  if (path.empty()) return state.SkipWithError("no ../shared/data/tum_fr1_rpy_100");
  for (auto _ : state) benchmark::DoNotOptimize(readColour(path).data());
  state.SetLabel(png::inflaterName(png::Inflater::kFastest));
}
BENCHMARK(BM_ReadColour)->Unit(benchmark::kMillisecond);

void BM_ReadDepth(benchmark::State& state) {
  const std::string path = framePath(1);
  if (path.empty()) return state.SkipWithError("no ../shared/data/tum_fr1_rpy_100");
  for (auto _ : state) benchmark::DoNotOptimize(readDepth(path, DepthEncoding{}).data());
  state.SetLabel(png::inflaterName(png::Inflater::kFastest));
}
BENCHMARK(BM_ReadDepth)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
