#pragma once
// The ROS-free half of rgbdslam_node: the Slam facade on a worker thread behind a bounded queue. This header is
// plain C++17 (no rgbdslam, Eigen or ROS headers) because ROS 1's message headers only compile as C++17, so the
// node's ROS half (rgbdslam_node.cpp) is a C++17 translation unit; node_core.cpp is C++20 like the rest.
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace rgbdslam::node {

struct Camera {
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::array<double, 5> distortion{};  ///< k1 k2 p1 p2 k3 (plumb_bob)
};

/// One synchronised pair as the node received it: depth in metres (0 = none), colour packed RGB (may be empty).
struct Frame {
  double stamp = 0;
  int width = 0, height = 0;
  std::vector<float> depth;
  std::vector<std::uint8_t> rgb;
};

struct Pose {
  double stamp = 0;
  std::array<double, 3> t{};
  std::array<double, 4> q{0, 0, 0, 1};  ///< x y z w
  bool tracked = true;
  std::size_t index = 0;
};

struct Stats {
  std::size_t received = 0, processed = 0, dropped = 0, tracking_failures = 0;
};

class Core {
 public:
  /// `documents`: `rgbdslam run` configuration documents (YAML text, where it came from), applied in order on
  /// top of the defaults (pipeline/odometry_pipeline.h: applyYamlConfig), built by the node from its ROS
  /// parameters; `queue_size` frames wait at most, newer ones are dropped while it is full.
  /// Throws std::runtime_error for an invalid configuration (unknown keys, bad values).
  Core(const std::vector<std::pair<std::string, std::string>>& documents, std::size_t queue_size);
  ~Core();
  /// Builds the stack for this camera (first camera_info) and starts the worker. Later calls are ignored.
  void start(const Camera& camera);
  bool started() const;
  /// Hands a frame to the worker; false when the queue is full and the frame was dropped (counted).
  bool push(Frame frame);
  /// Called on the worker thread after every processed frame.
  void onPose(std::function<void(const Pose&)> callback);
  /// The map's surface points (x y z and colour), empty before the first fused frame. Serialised with the worker.
  void mapCloud(std::vector<std::array<float, 3>>& xyz, std::vector<std::array<std::uint8_t, 3>>& rgb);
  /// Writes the map as a PLY mesh; false with the reason in `message` on failure.
  bool saveMesh(const std::string& path, std::string& message);
  /// Forgets the map and the trajectory: the next processed frame (queued ones included) starts a new world.
  void reset();
  /// Drains the queue, joins the worker; idempotent.
  void stop();
  Stats stats() const;
  std::string trackerName() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace rgbdslam::node
