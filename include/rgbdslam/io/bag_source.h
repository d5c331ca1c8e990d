#pragma once
// ROS 1 bags as datasets, in the TUM RGB-D benchmark's own bag layout (the .bag files next to its .tgz):
//   /camera/rgb/image_color   sensor_msgs/Image, rgb8 or bgr8
//   /camera/depth/image       sensor_msgs/Image, 32FC1 in metres (NaN = no measurement), or a 16UC1 (mono16)
//                             topic in millimetres (0 = none)
//   /camera/rgb/camera_info   sensor_msgs/CameraInfo: intrinsics and plumb_bob distortion (else the depth topic's
//                             camera_info)
// Colour and depth are associated by header stamps exactly as rgb.txt and depth.txt of a folder are
// (associateStamps, associate.py's rule), so a bag and the folder it came from give the same frames.
// Only available when rgbdslam is built with the ROS packages (RGBDSLAM_HAVE_ROSBAG).
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/frame_source.h"

namespace rgbdslam {

struct BagOptions {
  std::string rgb_topic = "/camera/rgb/image_color";
  std::string depth_topic = "/camera/depth/image";
  /// Empty: <rgb topic's namespace>/camera_info, else <depth topic's namespace>/camera_info.
  std::string camera_info_topic;
  std::string camera;             ///< preset or camera.yaml overriding camera_info (then camera_info may be absent)
  std::string groundtruth;        ///< TUM trajectory file for ATE/RPE (bags carry none)
  double max_difference = 0.02;   ///< association window (s), as for lists
};

/// True for a path ending in ".bag".
bool isBagSpec(const std::string& spec);

/// A bag behind the FrameSource interface. Opening reads the bag's index and every image message's header (one
/// pass, nothing kept but stamps and the messages' positions); frames are then decoded one at a time, in
/// stream order with next() or at random with load(i). Throws Error naming the bag and the topic for: a missing
/// or unreadable bag, a missing image topic (the topics found are listed), an encoding other than the ones above,
/// no camera_info (and no --camera), images whose size differs from camera_info, no associated pair.
class BagFrameSource final : public FrameSource {
 public:
  BagFrameSource(const std::string& path, const BagOptions& options = {});
  ~BagFrameSource() override;

  std::size_t size() const override;
  RgbdFrame load(std::size_t i) const override;
  const SensorConfig& sensor() const override { return sensor_; }
  const std::string& sensorSource() const override { return sensor_source_; }
  const std::optional<Trajectory>& groundTruth() const override { return ground_truth_; }
  const std::string& name() const override { return path_; }
  /// Colour and depth stamps of frame i (the depth stamp is what the folder's depth.txt would say).
  std::pair<double, double> stamps(std::size_t i) const;
  /// "32FC1" or "16UC1": how the depth topic stores depth.
  const std::string& depthEncoding() const { return depth_encoding_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string path_;
  SensorConfig sensor_;
  std::string sensor_source_, depth_encoding_;
  std::optional<Trajectory> ground_truth_;
};

/// Writes a TUM-layout bag: for each frame, colour (rgb8) on options.rgb_topic and depth on options.depth_topic
/// (32FC1 metres with NaN for 0, or 16UC1 millimetres when depth_mm), each with a camera_info message on
/// <namespace>/camera_info; header stamps = the frame's colour and depth stamps, frame id `frame_id`.
class BagWriter {
 public:
  BagWriter(const std::string& path, const SensorConfig& sensor, const BagOptions& options = {},
            bool depth_mm = false, std::string frame_id = "openni_rgb_optical_frame");
  ~BagWriter();
  void write(const RgbdFrame& frame, double depth_timestamp);
  void close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace rgbdslam
