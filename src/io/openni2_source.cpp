// openni2://[URI]: the first OpenNI2 device (Kinect, Xtion, Astra), the device with that URI, or an .oni recording.
// Depth in millimetres registered to colour where the device supports it; colour RGB888; both 640x480.
#include <OpenNI.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/live_source.h"

static_assert(sizeof(rgbdslam::Rgb8) == 3, "colour rows are copied as packed RGB");

namespace rgbdslam {
namespace {

class Openni2FrameSource final : public FrameSource {
 public:
  Openni2FrameSource(const std::string& spec, const LiveOptions& options) : spec_(spec), options_(options) {
    const std::string uri = spec.substr(std::strlen("openni2://"));
    if (openni::OpenNI::initialize() != openni::STATUS_OK)
      fail("{}: no device found (OpenNI2 failed to initialise: {})", spec, openni::OpenNI::getExtendedError());
    initialised_ = true;
    const bool file = !uri.empty() && std::filesystem::is_regular_file(uri);
    if (!uri.empty() && !file && uri.size() > 4 && uri.compare(uri.size() - 4, 4, ".oni") == 0)
      fail("{}: recording {} not found", spec, uri);
    if (!file) {
      openni::Array<openni::DeviceInfo> devices;
      openni::OpenNI::enumerateDevices(&devices);
      if (devices.getSize() == 0)
        fail("{}: no device found (OpenNI2 sees no Kinect/Xtion/Astra; is it plugged in, and are the USB "
             "permissions set?)", spec);
    }
    if (device_.open(uri.empty() ? openni::ANY_DEVICE : uri.c_str()) != openni::STATUS_OK)
      fail("{}: no device found{}: {}", spec, uri.empty() ? "" : " with URI " + uri,
           openni::OpenNI::getExtendedError());
    if (device_.isFile() && device_.getPlaybackControl()) device_.getPlaybackControl()->setRepeatEnabled(false);
    if (depth_.create(device_, openni::SENSOR_DEPTH) != openni::STATUS_OK ||
        colour_.create(device_, openni::SENSOR_COLOR) != openni::STATUS_OK)
      fail("{}: the device has no depth or no colour stream: {}", spec, openni::OpenNI::getExtendedError());
    if (!device_.isFile()) {
      openni::VideoMode dm = depth_.getVideoMode();
      dm.setResolution(640, 480);
      dm.setFps(30);
      dm.setPixelFormat(openni::PIXEL_FORMAT_DEPTH_1_MM);
      openni::VideoMode cm = colour_.getVideoMode();
      cm.setResolution(640, 480);
      cm.setFps(30);
      cm.setPixelFormat(openni::PIXEL_FORMAT_RGB888);
      if (depth_.setVideoMode(dm) != openni::STATUS_OK || colour_.setVideoMode(cm) != openni::STATUS_OK)
        fail("{}: the device refused 640x480 depth (mm) / RGB888: {}", spec, openni::OpenNI::getExtendedError());
      if (device_.isImageRegistrationModeSupported(openni::IMAGE_REGISTRATION_DEPTH_TO_COLOR))
        device_.setImageRegistrationMode(openni::IMAGE_REGISTRATION_DEPTH_TO_COLOR);
      else
        spdlog::warn("{}: the device cannot register depth to colour; colour and depth pixels are not aligned", spec);
      device_.setDepthColorSyncEnabled(true);
    }
    if (depth_.start() != openni::STATUS_OK || colour_.start() != openni::STATUS_OK)
      fail("{}: cannot start the streams: {}", spec, openni::OpenNI::getExtendedError());
    const openni::VideoMode cm = colour_.getVideoMode();
    const int w = cm.getResolutionX(), h = cm.getResolutionY();
    if (!options.camera.empty()) {
      sensor_ = resolveCamera(options.camera);
      sensor_source_ = "--camera " + options.camera;
    } else {
      // Pinhole from the colour stream's field of view (the registered depth shares it).
      sensor_ = kinectV1Nominal();
      sensor_.name = "openni2_device";
      sensor_.camera.width = w;
      sensor_.camera.height = h;
      const double hfov = colour_.getHorizontalFieldOfView(), vfov = colour_.getVerticalFieldOfView();
      if (hfov > 0 && vfov > 0) {
        sensor_.camera.fx = w / (2.0 * std::tan(hfov / 2.0));
        sensor_.camera.fy = h / (2.0 * std::tan(vfov / 2.0));
        sensor_.camera.cx = (w - 1) / 2.0;
        sensor_.camera.cy = (h - 1) / 2.0;
        sensor_source_ = "OpenNI2 field of view";
      } else {
        sensor_source_ = "Kinect v1 nominal intrinsics (the device reports no field of view)";
      }
    }
    sensor_.depth.scale = 1000.0;
    sensor_.depth.invalid = {0};
    spdlog::info("{}: {} open, {}x{}, camera from {}", spec, device_.getDeviceInfo().getName(), w, h, sensor_source_);
  }

  ~Openni2FrameSource() override {
    depth_.stop();
    colour_.stop();
    depth_.destroy();
    colour_.destroy();
    if (device_.isValid()) device_.close();
    if (initialised_) openni::OpenNI::shutdown();
  }

  bool randomAccess() const override { return false; }

  std::optional<RgbdFrame> next() override {
    if (ended_) return std::nullopt;
    openni::VideoFrameRef d, c;
    const int timeout_ms = static_cast<int>(options_.timeout_s * 1000);
    if (!read(depth_, d, timeout_ms) || !read(colour_, c, timeout_ms)) {
      ended_ = true;
      if (device_.isFile()) return std::nullopt;  // the recording is over
      fail("{}: no frame from the device for {} s", spec_, options_.timeout_s);
    }
    const int w = sensor_.camera.width, h = sensor_.camera.height;
    if (d.getWidth() != w || d.getHeight() != h || c.getWidth() != w || c.getHeight() != h)
      fail("{}: frame {} is {}x{} depth, {}x{} colour; the camera is {}x{}", spec_, count_, d.getWidth(),
           d.getHeight(), c.getWidth(), c.getHeight(), w, h);
    RgbdFrame frame;
    frame.index = static_cast<int>(count_++);
    frame.timestamp = hostSeconds();
    frame.depth = DepthImage(w, h);
    const double to_metres = d.getVideoMode().getPixelFormat() == openni::PIXEL_FORMAT_DEPTH_100_UM ? 1e-4 : 1e-3;
    for (int v = 0; v < h; ++v) {
      const auto* src = reinterpret_cast<const std::uint16_t*>(static_cast<const char*>(d.getData()) + v * d.getStrideInBytes());
      float* dst = frame.depth.row(v);
      for (int u = 0; u < w; ++u) dst[u] = static_cast<float>(src[u] * to_metres);
    }
    frame.colour = ColourImage(w, h);
    for (int v = 0; v < h; ++v)
      std::memcpy(static_cast<void*>(frame.colour.row(v)), static_cast<const char*>(c.getData()) + v * c.getStrideInBytes(),
                  static_cast<std::size_t>(w) * 3);
    return frame;
  }

  const SensorConfig& sensor() const override { return sensor_; }
  const std::string& sensorSource() const override { return sensor_source_; }
  const std::optional<Trajectory>& groundTruth() const override { return ground_truth_; }
  const std::string& name() const override { return spec_; }

 private:
  static bool read(openni::VideoStream& stream, openni::VideoFrameRef& frame, int timeout_ms) {
    openni::VideoStream* streams[] = {&stream};
    int ready = -1;
    if (openni::OpenNI::waitForAnyStream(streams, 1, &ready, timeout_ms) != openni::STATUS_OK) return false;
    return stream.readFrame(&frame) == openni::STATUS_OK && frame.isValid();
  }

  std::string spec_;
  LiveOptions options_;
  bool initialised_ = false, ended_ = false;
  openni::Device device_;
  openni::VideoStream depth_, colour_;
  std::size_t count_ = 0;
  SensorConfig sensor_;
  std::string sensor_source_;
  std::optional<Trajectory> ground_truth_;
};

}  // namespace

std::unique_ptr<FrameSource> openOpenni2Source(const std::string& spec, const LiveOptions& options) {
  return std::make_unique<Openni2FrameSource>(spec, options);
}

}  // namespace rgbdslam
