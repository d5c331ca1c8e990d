// `rgbdslam convert`: between a TUM folder and a ROS 1 bag in the TUM benchmark's layout (both ways), and from any
// source to a fakenect dump that the freenect source replays under fakenect.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include "commands.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/io/image_io.h"
#include "rgbdslam/io/live_source.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/pipeline/source_factory.h"
#ifdef RGBDSLAM_HAVE_ROSBAG
#include "rgbdslam/io/bag_source.h"
#endif

namespace fs = std::filesystem;

namespace rgbdslam::app {
namespace {

struct ConvertArgs {
  std::string from, to, to_fakenect, camera, rgb_topic = "/camera/rgb/image_color",
                                             depth_topic = "/camera/depth/image", groundtruth;
  int max_frames = 0;
  bool depth_mm = false;
};

/// The depth stamp of the frame just read: what depth.txt (or the bag's depth header) says, else the colour stamp.
double depthStamp(const FrameSource& source, const RgbdFrame& frame) {
  if (const auto* folder = dynamic_cast<const TumFrameSource*>(&source))
    return folder->dataset().entry(static_cast<std::size_t>(frame.index)).depth_timestamp;
#ifdef RGBDSLAM_HAVE_ROSBAG
  if (const auto* bag = dynamic_cast<const BagFrameSource*>(&source))
    return bag->stamps(static_cast<std::size_t>(frame.index)).second;
#endif
  return frame.timestamp;
}

std::size_t writeFolder(FrameSource& source, const std::string& out, std::size_t max_frames) {
  std::error_code ec;
  fs::create_directories(fs::path(out) / "rgb", ec);
  fs::create_directories(fs::path(out) / "depth", ec);
  if (ec) fail("convert: cannot create {}: {}", out, ec.message());
  SensorConfig sensor = source.sensor();
  sensor.depth.scale = 5000.0;  // TUM's PNG encoding
  sensor.depth.invalid = {0};
  std::ofstream rgb_list(fs::path(out) / "rgb.txt"), depth_list(fs::path(out) / "depth.txt");
  if (!rgb_list || !depth_list) fail("convert: cannot write the lists in {}", out);
  rgb_list << "# color images\n# file: '" << source.name() << "'\n# timestamp filename\n";
  depth_list << "# depth maps\n# file: '" << source.name() << "'\n# timestamp filename\n";
  std::size_t n = 0;
  while (max_frames == 0 || n < max_frames) {
    const std::optional<RgbdFrame> frame = source.next();
    if (!frame) break;
    const double t_depth = depthStamp(source, *frame);
    const std::string rgb_name = fmt::format("rgb/{:.6f}.png", frame->timestamp);
    const std::string depth_name = fmt::format("depth/{:.6f}.png", t_depth);
    writeColour((fs::path(out) / rgb_name).string(), frame->colour);
    writeDepth((fs::path(out) / depth_name).string(), frame->depth, sensor.depth.scale);
    rgb_list << fmt::format("{:.6f} {}\n", frame->timestamp, rgb_name);
    depth_list << fmt::format("{:.6f} {}\n", t_depth, depth_name);
    ++n;
  }
  if (!rgb_list || !depth_list) fail("convert: writing the lists in {} failed", out);
  writeCameraYaml((fs::path(out) / "camera.yaml").string(), sensor);
  if (source.groundTruth()) writeTumTrajectory((fs::path(out) / "groundtruth.txt").string(), *source.groundTruth());
  return n;
}

#ifdef RGBDSLAM_HAVE_ROSBAG
std::size_t writeBag(FrameSource& source, const std::string& out, const ConvertArgs& args, std::size_t max_frames) {
  BagOptions options;
  options.rgb_topic = args.rgb_topic;
  options.depth_topic = args.depth_topic;
  if (fs::path(out).has_parent_path()) fs::create_directories(fs::path(out).parent_path());
  BagWriter writer(out, source.sensor(), options, args.depth_mm);
  std::size_t n = 0;
  while (max_frames == 0 || n < max_frames) {
    const std::optional<RgbdFrame> frame = source.next();
    if (!frame) break;
    writer.write(*frame, depthStamp(source, *frame));
    ++n;
  }
  writer.close();
  return n;
}
#endif

void runConvert(const ConvertArgs& args) {
  if (args.from.empty()) fail("convert: --from SOURCE is required (a TUM folder, FILE.bag, synthetic[:...])");
  if (args.to.empty() == args.to_fakenect.empty()) fail("convert: give exactly one of --to OUT and --to-fakenect DIR");
  RunOptions options;
  options.dataset = args.from;
  options.camera = args.camera;
  options.rgb_topic = args.rgb_topic;
  options.depth_topic = args.depth_topic;
  options.groundtruth = args.groundtruth;
  nlohmann::json report;
  std::unique_ptr<FrameSource> source = openFrameSource(options, report);
  const auto max_frames = static_cast<std::size_t>(std::max(0, args.max_frames));
  const Timer timer;
  std::size_t n = 0;
  std::string what;
  if (!args.to_fakenect.empty()) {
    n = writeFakenectDump(*source, args.to_fakenect, max_frames);
    what = "fakenect dump " + args.to_fakenect;
  } else if (args.to.size() > 4 && args.to.compare(args.to.size() - 4, 4, ".bag") == 0) {
#ifdef RGBDSLAM_HAVE_ROSBAG
    n = writeBag(*source, args.to, args, max_frames);
    what = fmt::format("bag {} ({}, {}, depth {})", args.to, args.rgb_topic, args.depth_topic,
                       args.depth_mm ? "16UC1 mm" : "32FC1 m");
#else
    fail("convert: {}: rgbdslam was built without ROS bag support (librosbag-dev, libsensor-msgs-dev)", args.to);
#endif
  } else {
    n = writeFolder(*source, args.to, max_frames);
    what = "TUM folder " + args.to;
  }
  fmt::print("wrote {} frames of {} to {} in {:.1f} s\n", n, source->name(), what, timer.elapsedMs() / 1000.0);
}

}  // namespace

void registerConvertCommand(CLI::App& root) {
  auto args = std::make_shared<ConvertArgs>();
  CLI::App* cmd = root.add_subcommand(
      "convert", "convert between a TUM folder and a ROS 1 bag in the TUM layout (OUT ending in .bag: a bag, else a "
                 "folder), or write a fakenect dump for replaying through freenect://");
  cmd->add_option("--from", args->from, "source: TUM folder, FILE.bag, synthetic[:scene[:trajectory]]");
  cmd->add_option("--to", args->to, "output: FILE.bag or a folder (created)");
  cmd->add_option("--to-fakenect", args->to_fakenect, "write a fakenect dump (INDEX.txt, d-*.pgm, r-*.ppm) to DIR");
  cmd->add_option("--camera", args->camera, "camera preset or camera.yaml overriding the source's");
  cmd->add_option("--rgb-topic", args->rgb_topic, "colour topic (read and written)")->capture_default_str();
  cmd->add_option("--depth-topic", args->depth_topic, "depth topic (read and written)")->capture_default_str();
  cmd->add_option("--groundtruth", args->groundtruth, "ground truth to copy into a folder (a bag carries none)");
  cmd->add_option("--max-frames", args->max_frames, "convert at most N frames (0 = all)");
  cmd->add_flag("--depth-mm", args->depth_mm, "write depth to a bag as 16UC1 millimetres instead of 32FC1 metres");
  cmd->callback([args] { runConvert(*args); });
}

}  // namespace rgbdslam::app
