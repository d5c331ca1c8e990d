#include "rgbdslam/pipeline/source_factory.h"

#include <spdlog/spdlog.h>

#include <filesystem>

#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/synth/generator.h"
#include "rgbdslam/synth/synthetic_source.h"

namespace fs = std::filesystem;

namespace rgbdslam {

/// "synthetic[:scene[:trajectory]]" -> frames rendered on the fly (with synthetic_write: first written to
/// out/dataset as a TUM folder, which is then read back); anything else is a TUM-layout folder.
std::unique_ptr<FrameSource> openFrameSource(const RunOptions& options, nlohmann::json& report) {
  DatasetOptions dataset_options;
  dataset_options.camera = options.camera;
  dataset_options.skip_bad_frames = options.skip_bad_frames;
  if (!synth::isSyntheticSpec(options.dataset)) return std::make_unique<TumFrameSource>(options.dataset, dataset_options);
  synth::SynthOptions so;
  so.frames = options.synthetic_frames;
  so.noise = options.synthetic_noise;
  so = synth::parseSyntheticSpec(options.dataset, so);
  report["synthetic"] = {{"scene", so.scene}, {"trajectory", so.trajectory}, {"frames", so.frames},
                         {"noise", so.noise}, {"seed", so.seed}, {"written", options.synthetic_write}};
  if (options.synthetic_write) {
    const std::string folder = (fs::path(options.out) / "dataset").string();
    spdlog::info("generating synthetic sequence: scene {}, trajectory {}, {} frames, noise {} -> {}", so.scene,
                 so.trajectory, so.frames, so.noise, folder);
    synth::writeSequence(so, folder);
    return std::make_unique<TumFrameSource>(folder, dataset_options);
  }
  synth::SyntheticSourceOptions source_options;
  if (!options.camera.empty()) {
    source_options.camera = resolveCamera(options.camera);
    source_options.camera_source = "--camera " + options.camera;
  }
  spdlog::info("synthetic sequence rendered on the fly: scene {}, trajectory {}, {} frames, noise {}", so.scene,
               so.trajectory, so.frames, so.noise);
  return std::make_unique<synth::SyntheticFrameSource>(so, source_options);
}

}  // namespace rgbdslam
