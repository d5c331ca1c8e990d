// Benchmarks of reading a frame's images (the reader thread's work, issue 13): the PNG decoder with each zlib
// inflater this build has (libdeflate, the in-process baseline, and ISA-L), and the whole readColour / readDepth
// (file read, checks, decode, conversion) of the first frame of TUM fr1/rpy (PNG colour and depth, every row
// Sub-filtered) and of 7-Scenes (JPEG colour, PNG depth mostly Paeth-filtered).
// Run with --benchmark_repetitions=5 --benchmark_report_aggregates_only=true for medians.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <string>

#include <fmt/format.h>

#include "io/png_inflate.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/io/image_io.h"

using namespace rgbdslam;

namespace {

const char* const kSequences[] = {"tum_fr1_rpy_100", "7scenes_500"};

/// The first frame's colour (kind 0) or depth (kind 1) image of sequence `seq`, empty without the data.
std::string framePath(int kind, int seq = 0) {
  const std::filesystem::path dir =
      std::filesystem::path(RGBDSLAM_DATA_DIR) / kSequences[seq] / (kind == 0 ? "rgb" : "depth");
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
  const std::string path = framePath(0, int(state.range(0)));
  if (path.empty()) return state.SkipWithError("no such sequence in ../shared/data");
  for (auto _ : state) benchmark::DoNotOptimize(readColour(path).data());
  state.SetLabel(fmt::format("{} {}", kSequences[state.range(0)], png::inflaterName(png::Inflater::kFastest)));
}
BENCHMARK(BM_ReadColour)->DenseRange(0, 1)->Unit(benchmark::kMillisecond);

void BM_ReadDepth(benchmark::State& state) {
  const std::string path = framePath(1, int(state.range(0)));
  if (path.empty()) return state.SkipWithError("no such sequence in ../shared/data");
  // The sequences' encodings (their camera.yaml): TUM 5000 units per metre, invalid 0; 7-Scenes mm, 0 and 65535.
  DepthEncoding encoding;
  if (state.range(0) == 1) encoding.scale = 1000.0, encoding.invalid = {0, 65535};
  for (auto _ : state) benchmark::DoNotOptimize(readDepth(path, encoding).data());
  state.SetLabel(fmt::format("{} {}", kSequences[state.range(0)], png::inflaterName(png::Inflater::kFastest)));
}
BENCHMARK(BM_ReadDepth)->DenseRange(0, 1)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
