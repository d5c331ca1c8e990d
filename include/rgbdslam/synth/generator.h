#pragma once
// Synthetic RGB-D sequences with exact ground truth: analytic scenes (planes, boxes, cylinders, spheres
// with procedural textures) ray-cast at the poses of a scripted camera trajectory, optionally through a
// Kinect-like noise model. Everything is deterministic in (options, seed): the same options give
// bit-identical images on the same build.
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/trajectory.h"

namespace rgbdslam::synth {

/// Most frames a sequence may have (a million: over 9 hours at 30 fps); more is refused before anything is
/// allocated or written.
inline constexpr int kMaxFrames = 1'000'000;

struct SynthOptions {
  std::string scene = "room";           ///< room | poster | corridor | room-mover
  std::string trajectory = "handheld";  ///< handheld | fast-rotation | loop
  int frames = 100;
  std::uint64_t seed = 0;
  std::string noise = "none";  ///< none | kinect
  double fps = 30.0;
};

/// Names accepted by SynthOptions, in the order `rgbdslam synth --list` prints them.
std::vector<std::string> sceneNames();
std::vector<std::string> trajectoryNames();
std::vector<std::string> noiseNames();
/// One line describing a scene / trajectory (for --list and docs).
std::string describeScene(const std::string& name);
std::string describeTrajectory(const std::string& name);

/// Timestamp of the first frame: frame k is stamped kFirstStamp + k / fps (rounded to the microsecond, so
/// the 6-decimal stamps in the written lists are exact).
inline constexpr double kFirstStamp = 1.0;

namespace detail {
class Scene;
struct RenderResult;
}

/// A rigid object moving through the scene (scene "room-mover": a person-sized box).
struct MovingObject {
  Eigen::Vector3d half_extents = Eigen::Vector3d::Zero();  ///< box half extents in its own frame (m)
  Trajectory path;  ///< T_world_object (the box centre; yaw about world z) at every frame's timestamp
};

class Generator {
 public:
  /// Throws Error for an unknown scene/trajectory/noise, frames < 1 or fps <= 0.
  explicit Generator(const SynthOptions& options);

  const SynthOptions& options() const { return options_; }
  int frames() const { return options_.frames; }
  /// 640x480, fx = fy = 525, cx = 319.5, cy = 239.5, no distortion, depth scale 5000, invalid {0}, registered.
  const SensorConfig& sensor() const { return sensor_; }
  /// T_world_cam of every frame at its timestamp (camera z forward, x right, y down; world z up).
  const Trajectory& groundTruth() const { return ground_truth_; }
  double timestamp(int k) const;

  /// Frame k with the configured noise: depth in metres (0 = no measurement) and colour.
  RgbdFrame render(int k) const;
  /// Frame k without any noise: exact ray-cast depth and clean colour.
  RgbdFrame renderNoiseless(int k) const;
  /// Noiseless view of the scene from any pose (index 0, timestamp 0; moving objects where they are at the
  /// first frame), for tests that need custom motion.
  RgbdFrame renderAt(const Eigen::Isometry3d& T_world_cam) const;

  /// The scene's moving objects with their exact paths (empty for static scenes).
  const std::vector<MovingObject>& movingObjects() const { return moving_objects_; }
  /// Frame k's moving-object labels: 1 + the object's index where a moving object is the visible surface
  /// (exact geometry, before any noise), 0 elsewhere; all 0 for static scenes.
  Image<std::uint8_t> movingObjectLabels(int k) const;

 private:
  RgbdFrame renderFrame(int k, bool noisy) const;
  detail::RenderResult renderView(int k) const;

  SynthOptions options_;
  SensorConfig sensor_;
  Trajectory ground_truth_;
  std::shared_ptr<const detail::Scene> scene_;
  std::vector<MovingObject> moving_objects_;
};

/// Writes a TUM-layout sequence: rgb/<stamp>.png, depth/<stamp>.png (16-bit, 5000/m), rgb.txt, depth.txt,
/// associations.txt, groundtruth.txt, camera.yaml. Creates out_dir; Error if it cannot.
void writeSequence(const SynthOptions& options, const std::string& out_dir);

}  // namespace rgbdslam::synth
