#include "rgbdslam/synth/generator.h"

#include <algorithm>
#include <cmath>

#include "rgbdslam/core/error.h"
#include "rgbdslam/synth/kinect_noise.h"
#include "scenes.h"

namespace rgbdslam::synth {
namespace {

bool contains(const std::vector<std::string>& names, const std::string& name) {
  return std::find(names.begin(), names.end(), name) != names.end();
}

std::string joined(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

SensorConfig syntheticSensor() {
  SensorConfig sensor;
  sensor.name = "synthetic";
  sensor.camera.width = 640;
  sensor.camera.height = 480;
  sensor.camera.fx = sensor.camera.fy = 525.0;
  sensor.camera.cx = 319.5;
  sensor.camera.cy = 239.5;
  sensor.depth.scale = 5000.0;
  sensor.depth.invalid = {0};
  sensor.colour_registered = true;
  return sensor;
}

}  // namespace

std::vector<std::string> sceneNames() { return {"room", "poster", "corridor", "room-mover"}; }
std::vector<std::string> trajectoryNames() { return {"handheld", "fast-rotation", "loop"}; }
std::vector<std::string> noiseNames() { return {"none", "kinect"}; }

std::string describeScene(const std::string& name) {
  if (name == "room") return "furnished 4 x 5 x 2.6 m room: textured walls, table, cabinet, shelves, boxes (3-D structure everywhere)";
  if (name == "poster") return "one flat wall with a richly textured poster (no geometry beyond the plane: ICP slides, photometric works)";
  if (name == "corridor") return "plain 2 m wide corridor of flat, faintly textured walls (little geometry along its axis, little texture)";
  if (name == "room-mover") return "the room with a person-sized textured box walking an ellipse in front of the camera (about 15-30 % of the view; exact path in Generator::movingObjects)";
  fail("synth: unknown scene '{}' (choose {})", name, joined(sceneNames()));
}

std::string describeTrajectory(const std::string& name) {
  if (name == "handheld") return "smooth hand-held wander, a few cm/s and a few deg/s, looking into the scene";
  if (name == "fast-rotation") return "fast yaw/pitch/roll (peaks 0.9-1.6 rad/s) from a nearly fixed position";
  if (name == "loop") return "closed path that returns exactly to its first pose at the last frame";
  fail("synth: unknown trajectory '{}' (choose {})", name, joined(trajectoryNames()));
}

Generator::Generator(const SynthOptions& options) : options_(options), sensor_(syntheticSensor()) {
  if (!contains(sceneNames(), options.scene))
    fail("synth: unknown scene '{}' (choose {})", options.scene, joined(sceneNames()));
  if (!contains(trajectoryNames(), options.trajectory))
    fail("synth: unknown trajectory '{}' (choose {})", options.trajectory, joined(trajectoryNames()));
  if (!contains(noiseNames(), options.noise))
    fail("synth: unknown noise model '{}' (choose {})", options.noise, joined(noiseNames()));
  if (options.frames < 1 || options.frames > kMaxFrames)
    fail("synth: --frames must be in 1..{}, got {}", kMaxFrames, options.frames);
  if (!(options.fps > 0) || !std::isfinite(options.fps) || options.fps > 1e6)
    fail("synth: --fps must be positive and at most 1e6, got {}", options.fps);

  std::vector<double> stamps(static_cast<std::size_t>(options.frames));
  for (int k = 0; k < options.frames; ++k)
    stamps[static_cast<std::size_t>(k)] = std::round((kFirstStamp + k / options.fps) * 1e6) / 1e6;
  for (std::size_t k = 1; k < stamps.size(); ++k)
    if (!(stamps[k] > stamps[k - 1]))
      fail("synth: --fps {} is too high: frames would share the same microsecond timestamp", options.fps);
  ground_truth_ = detail::buildTrajectory(options.scene, options.trajectory, stamps, options.seed);
  scene_ = detail::buildScene(options.scene, options.seed);
  for (const detail::Mover& mover : scene_->movers) {
    MovingObject object;
    object.half_extents = mover.half_extents;
    for (const auto& pose : ground_truth_) object.path.push_back({pose.timestamp, mover.poseAt(pose.timestamp - stamps.front())});
    moving_objects_.push_back(std::move(object));
  }
}

detail::RenderResult Generator::renderView(int k) const {
  const double t = timestamp(k) - ground_truth_.front().timestamp;
  const Eigen::Isometry3d& T_world_cam = ground_truth_[static_cast<std::size_t>(k)].T_world_cam;
  if (scene_->movers.empty()) return scene_->render(sensor_.camera, T_world_cam);
  return scene_->render(sensor_.camera, T_world_cam, scene_->moverPrimitives(t));
}

Image<std::uint8_t> Generator::movingObjectLabels(int k) const {
  if (scene_->movers.empty()) {
    timestamp(k);  // range check
    return Image<std::uint8_t>(sensor_.camera.width, sensor_.camera.height, 0);
  }
  return renderView(k).extra_label;
}

double Generator::timestamp(int k) const {
  if (k < 0 || k >= options_.frames) fail("synth: frame {} is outside the sequence [0, {})", k, options_.frames);
  return ground_truth_[static_cast<std::size_t>(k)].timestamp;
}

RgbdFrame Generator::render(int k) const { return renderFrame(k, options_.noise == "kinect"); }
RgbdFrame Generator::renderNoiseless(int k) const { return renderFrame(k, false); }

RgbdFrame Generator::renderFrame(int k, bool noisy) const {
  const double stamp = timestamp(k);
  detail::RenderResult view = renderView(k);
  if (noisy) applyKinectNoise(view.depth, view.cos_incidence, view.colour, options_.seed, k);
  RgbdFrame frame;
  frame.index = k;
  frame.timestamp = stamp;
  frame.depth = std::move(view.depth);
  frame.colour = std::move(view.colour);
  return frame;
}

RgbdFrame Generator::renderAt(const Eigen::Isometry3d& T_world_cam) const {
  detail::RenderResult view = scene_->movers.empty() ? scene_->render(sensor_.camera, T_world_cam)
                                                     : scene_->render(sensor_.camera, T_world_cam, scene_->moverPrimitives(0.0));
  RgbdFrame frame;
  frame.depth = std::move(view.depth);
  frame.colour = std::move(view.colour);
  return frame;
}

}  // namespace rgbdslam::synth
