#include "rgbdslam/synth/synthetic_source.h"

#include <fmt/format.h>

#include <vector>

#include "rgbdslam/core/error.h"

namespace rgbdslam::synth {

bool isSyntheticSpec(const std::string& spec) { return spec == "synthetic" || spec.rfind("synthetic:", 0) == 0; }

SynthOptions parseSyntheticSpec(const std::string& spec, SynthOptions defaults) {
  if (!isSyntheticSpec(spec)) fail("dataset '{}': expected synthetic[:scene[:trajectory]]", spec);
  std::vector<std::string> parts;
  for (std::size_t start = 0, end; start <= spec.size(); start = end + 1) {
    end = spec.find(':', start);
    if (end == std::string::npos) end = spec.size();
    parts.push_back(spec.substr(start, end - start));
  }
  if (parts.size() > 3) fail("dataset '{}': expected synthetic[:scene[:trajectory]]", spec);
  if (parts.size() > 1 && !parts[1].empty()) defaults.scene = parts[1];
  if (parts.size() > 2 && !parts[2].empty()) defaults.trajectory = parts[2];
  return defaults;
}

SyntheticFrameSource::SyntheticFrameSource(const SynthOptions& options, const SyntheticSourceOptions& source_options)
    : generator_(options),
      source_options_(source_options),
      sensor_(source_options.camera ? *source_options.camera : generator_.sensor()),
      sensor_source_(source_options.camera ? source_options.camera_source : "synthetic generator"),
      name_(fmt::format("synthetic:{}:{}", options.scene, options.trajectory)),
      ground_truth_(generator_.groundTruth()) {
  const PinholeCamera& rendered = generator_.sensor().camera;
  if (sensor_.camera.width != rendered.width || sensor_.camera.height != rendered.height)
    fail("{}: frames are rendered at {}x{}, but the camera ({}) is {}x{}", name_, rendered.width, rendered.height,
         sensor_source_, sensor_.camera.width, sensor_.camera.height);
}

RgbdFrame SyntheticFrameSource::load(std::size_t i) const {
  if (i >= size()) fail("{}: frame {} requested, it has {}", name_, i, size());
  RgbdFrame frame = generator_.render(static_cast<int>(i));
  if (source_options_.quantise_depth) frame.depth = quantiseDepth(frame.depth, sensor_.depth);
  return frame;
}

}  // namespace rgbdslam::synth
