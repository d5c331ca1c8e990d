#include "rgbdslam/pipeline/source_factory.h"

#include <spdlog/spdlog.h>

#include <filesystem>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/live_source.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/synth/generator.h"
#include "rgbdslam/synth/synthetic_source.h"
#ifdef RGBDSLAM_HAVE_ROSBAG
#include "rgbdslam/io/bag_source.h"
#endif

namespace fs = std::filesystem;

namespace rgbdslam {
namespace {

/// Another source with the ground truth of --groundtruth FILE.
class GroundTruthOverride final : public FrameSource {
 public:
  GroundTruthOverride(std::unique_ptr<FrameSource> inner, Trajectory truth)
      : inner_(std::move(inner)), truth_(std::move(truth)) {}
  std::optional<RgbdFrame> next() override { return inner_->next(); }
  bool randomAccess() const override { return inner_->randomAccess(); }
  std::optional<std::size_t> knownSize() const override { return inner_->knownSize(); }
  std::size_t size() const override { return inner_->size(); }
  RgbdFrame load(std::size_t i) const override { return inner_->load(i); }
  const SensorConfig& sensor() const override { return inner_->sensor(); }
  const std::string& sensorSource() const override { return inner_->sensorSource(); }
  const std::optional<Trajectory>& groundTruth() const override { return truth_; }
  const std::string& name() const override { return inner_->name(); }

 private:
  std::unique_ptr<FrameSource> inner_;
  std::optional<Trajectory> truth_;
};

bool isBagPath(const std::string& spec) { return spec.size() > 4 && spec.compare(spec.size() - 4, 4, ".bag") == 0; }

std::unique_ptr<FrameSource> openSource(const RunOptions& options, nlohmann::json& report) {
  DatasetOptions dataset_options;
  dataset_options.camera = options.camera;
  dataset_options.skip_bad_frames = options.skip_bad_frames;
  if (isBagPath(options.dataset)) {
#ifdef RGBDSLAM_HAVE_ROSBAG
    BagOptions bag;
    bag.rgb_topic = options.rgb_topic;
    bag.depth_topic = options.depth_topic;
    bag.camera = options.camera;
    auto source = std::make_unique<BagFrameSource>(options.dataset, bag);
    report["bag"] = {{"rgb_topic", bag.rgb_topic}, {"depth_topic", bag.depth_topic},
                     {"depth_encoding", source->depthEncoding()}, {"pairs", source->size()}};
    return source;
#else
    fail("{}: rgbdslam was built without ROS bag support (install librosbag-dev and libsensor-msgs-dev, "
         "scripts/setup.sh, and rebuild)", options.dataset);
#endif
  }
  LiveOptions live;
  live.camera = options.camera;
  if (isFreenectSpec(options.dataset)) return openFreenectSource(options.dataset, live);
  if (isOpenni2Spec(options.dataset)) return openOpenni2Source(options.dataset, live);
  if (options.dataset.find("://") != std::string::npos)
    fail("--dataset {}: unknown kind of source (folder, synthetic[:scene[:trajectory]], FILE.bag, freenect://N, "
         "openni2://[URI])", options.dataset);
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

}  // namespace

/// Dispatch on the spec: "FILE.bag" -> a ROS 1 bag (io/bag_source.h); "freenect://N", "openni2://[URI]" -> a live
/// sensor (io/live_source.h); "synthetic[:scene[:trajectory]]" -> frames rendered on the fly (with
/// synthetic_write: first written to out/dataset as a TUM folder, which is then read back); anything else is a
/// TUM-layout folder. options.groundtruth replaces the source's ground truth.
std::unique_ptr<FrameSource> openFrameSource(const RunOptions& options, nlohmann::json& report) {
  std::unique_ptr<FrameSource> source = openSource(options, report);
  if (options.groundtruth.empty()) return source;
  report["groundtruth"] = options.groundtruth;
  return std::make_unique<GroundTruthOverride>(std::move(source), readTumTrajectory(options.groundtruth));
}

}  // namespace rgbdslam
