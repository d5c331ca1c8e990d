#pragma once
// The ROS side of bag_source.cpp, compiled as C++17: ROS 1's generated message headers do not compile as C++20
// (std::allocator<void>::rebind is gone). Plain types only here, no rgbdslam or ROS headers; errors are
// std::runtime_error, which bag_source.cpp turns into rgbdslam::Error naming the bag.
#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace rgbdslam::rosraw {

struct Image {
  double stamp = 0;  ///< header stamp, seconds
  std::uint32_t width = 0, height = 0, step = 0;
  std::string encoding, frame_id;
  bool bigendian = false;
  std::vector<std::uint8_t> data;
};

struct CameraInfo {
  double stamp = 0;
  std::uint32_t width = 0, height = 0;
  std::string distortion_model, frame_id;
  std::vector<double> D;
  std::array<double, 9> K{};
};

class BagReader {
 public:
  explicit BagReader(const std::string& path);
  ~BagReader();
  /// topic -> message type ("sensor_msgs/Image") of every connection in the bag.
  std::map<std::string, std::string> topics() const;
  std::optional<CameraInfo> firstCameraInfo(const std::string& topic) const;
  /// Visits every message of the two topics in bag order with its header stamp; `handle` names it for read().
  /// Only the header is decoded.
  void scanStamps(const std::string& topic_a, const std::string& topic_b,
                  const std::function<void(bool is_a, double stamp, std::size_t handle)>& visit);
  /// The image message behind a handle from scanStamps.
  Image readImage(std::size_t handle) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class BagWriter {
 public:
  explicit BagWriter(const std::string& path);
  ~BagWriter();
  void write(const std::string& topic, const Image& image, std::uint32_t seq);
  void write(const std::string& topic, const CameraInfo& info, std::uint32_t seq);
  void close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace rgbdslam::rosraw
