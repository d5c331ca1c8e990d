// freenect://N: a Kinect v1 through libfreenect's asynchronous API. The event loop runs inside next() (one
// freenect_process_events call per USB packet batch, or per dump line under fakenect), so the end of a fakenect
// replay is seen as the end of the stream -- libfreenect's sync wrapper would block forever there.
#include <dlfcn.h>
#include <libfreenect.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <vector>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/live_source.h"

static_assert(sizeof(rgbdslam::Rgb8) == 3, "colour rows are copied as packed RGB");

namespace rgbdslam {
namespace {

class FreenectFrameSource final : public FrameSource {
 public:
  FreenectFrameSource(const std::string& spec, const LiveOptions& options) : spec_(spec), options_(options) {
    const std::string number = spec.substr(std::strlen("freenect://"));
    char* end = nullptr;
    const long index = number.empty() ? 0 : std::strtol(number.c_str(), &end, 10);
    if (!number.empty() && (*end != '\0' || index < 0)) fail("{}: expected freenect://N with a device number N >= 0", spec);
    replay_ = std::getenv("FAKENECT_PATH") != nullptr;
    if (replay_) {
      // fakenect 0.5 knows only the 11-bit mode and hands the recorded bytes through unchanged: a dump written by
      // `rgbdslam convert --to-fakenect` (marked by rgbdslam_dump.txt) holds registered millimetres, one recorded
      // by fakenect-record from a Kinect holds 11-bit disparity (converted below, not registered to colour).
      const std::string marker = std::string(std::getenv("FAKENECT_PATH")) + "/rgbdslam_dump.txt";
      replay_disparity_ = !std::ifstream(marker).good();
      if (replay_disparity_)
        spdlog::warn("{}: {} has no rgbdslam_dump.txt: reading 11-bit disparity, depth not registered to colour",
                     spec, std::getenv("FAKENECT_PATH"));
    }
    if (freenect_init(&ctx_, nullptr) < 0 || !ctx_) fail("{}: no device found (libfreenect cannot initialise USB)", spec);
    freenect_set_log_level(ctx_, FREENECT_LOG_ERROR);
    freenect_select_subdevices(ctx_, FREENECT_DEVICE_CAMERA);
    const int devices = freenect_num_devices(ctx_);
    if (devices <= 0) {
      freenect_shutdown(ctx_);
      fail("{}: no device found (libfreenect sees no Kinect; is it plugged in, powered, and are the USB "
           "permissions set? To replay a recording: fakenect DUMP rgbdslam ...)", spec);
    }
    if (index >= devices) {
      freenect_shutdown(ctx_);
      fail("{}: no device found with number {} ({} Kinect(s) connected)", spec, index, devices);
    }
    if (freenect_open_device(ctx_, &dev_, static_cast<int>(index)) < 0) {
      freenect_shutdown(ctx_);
      fail("{}: cannot open Kinect {} (in use by another program, or USB permissions)", spec, index);
    }
    freenect_set_user(dev_, this);
    depth_buffer_.resize(640 * 480);
    video_buffer_.resize(640 * 480 * 3);
    const freenect_frame_mode depth_mode = freenect_find_depth_mode(
        FREENECT_RESOLUTION_MEDIUM, replay_ ? FREENECT_DEPTH_11BIT : FREENECT_DEPTH_REGISTERED);
    const freenect_frame_mode video_mode = freenect_find_video_mode(FREENECT_RESOLUTION_MEDIUM, FREENECT_VIDEO_RGB);
    if (freenect_set_depth_mode(dev_, depth_mode) < 0 || freenect_set_video_mode(dev_, video_mode) < 0) {
      close();
      fail("{}: the Kinect refused 640x480 registered depth / RGB", spec);
    }
    freenect_set_depth_buffer(dev_, depth_buffer_.data());
    freenect_set_video_buffer(dev_, video_buffer_.data());
    freenect_set_depth_callback(dev_, [](freenect_device* d, void*, uint32_t) {
      static_cast<FreenectFrameSource*>(freenect_get_user(d))->depth_new_ = true;
    });
    freenect_set_video_callback(dev_, [](freenect_device* d, void*, uint32_t) {
      static_cast<FreenectFrameSource*>(freenect_get_user(d))->video_new_ = true;
    });
    if (freenect_start_depth(dev_) < 0 || freenect_start_video(dev_) < 0) {
      close();
      fail("{}: cannot start the Kinect's depth and colour streams", spec);
    }
    // Intrinsics: --camera, else the device's registration data (freenect_camera_to_world maps the registered
    // image with f = reference distance / (2 * reference pixel size), centre (320, 240)); fakenect has none.
    if (!options.camera.empty()) {
      sensor_ = resolveCamera(options.camera);
      sensor_source_ = "--camera " + options.camera;
    } else {
      using CameraToWorld = void (*)(freenect_device*, int, int, int, double*, double*);
      auto* camera_to_world = reinterpret_cast<CameraToWorld>(dlsym(RTLD_DEFAULT, "freenect_camera_to_world"));
      sensor_ = kinectV1Nominal();
      sensor_source_ = "Kinect v1 nominal intrinsics (fakenect replay has no registration data)";
      if (camera_to_world && !replay_) {
        double wx = 0, wy = 0;
        camera_to_world(dev_, 420, 340, 1000, &wx, &wy);
        if (wx > 0 && wy > 0) {
          sensor_.name = "kinect_v1_device";
          sensor_.camera.fx = 100.0 * 1000.0 / wx;
          sensor_.camera.fy = 100.0 * 1000.0 / wy;
          sensor_.camera.cx = 320.0;
          sensor_.camera.cy = 240.0;
          sensor_source_ = "Kinect registration data (libfreenect)";
        }
      }
    }
    if (sensor_.camera.width != 640 || sensor_.camera.height != 480)
      fail("{}: the camera ({}) is {}x{}, the Kinect delivers 640x480", spec, sensor_source_, sensor_.camera.width,
           sensor_.camera.height);
    sensor_.depth.scale = 1000.0;
    sensor_.depth.invalid = {0};
    spdlog::info("{}: Kinect {} of {} open{}, camera from {}", spec, index, devices,
                 replay_ ? " (fakenect replay of " + std::string(std::getenv("FAKENECT_PATH")) + ")" : "",
                 sensor_source_);
  }

  ~FreenectFrameSource() override { close(); }

  bool randomAccess() const override { return false; }

  std::optional<RgbdFrame> next() override {
    if (ended_) return std::nullopt;
    depth_new_ = video_new_ = false;
    const double start = hostSeconds();
    while (!(depth_new_ && video_new_)) {
      if (freenect_process_events(ctx_) < 0) {
        ended_ = true;
        if (replay_) return std::nullopt;  // fakenect: the dump is over
        fail("{}: the Kinect stopped delivering frames (libfreenect event error) after {} frames", spec_, count_);
      }
      if (hostSeconds() - start > options_.timeout_s) {
        ended_ = true;
        if (replay_) return std::nullopt;
        fail("{}: no frame from the Kinect for {} s", spec_, options_.timeout_s);
      }
    }
    RgbdFrame frame;
    frame.index = static_cast<int>(count_++);
    frame.timestamp = hostSeconds();
    frame.depth = DepthImage(640, 480);
    for (std::size_t i = 0; i < depth_buffer_.size(); ++i) {
      const std::uint16_t raw = depth_buffer_[i];
      if (replay_disparity_)  // Kinect v1 disparity -> metres (the OpenKinect calibration fit); 2047 = none
        frame.depth.data()[i] = raw >= 2047 ? 0.0f : static_cast<float>(1.0 / (raw * -0.0030711016 + 3.3309495161));
      else
        frame.depth.data()[i] = raw == FREENECT_DEPTH_MM_NO_VALUE || raw > FREENECT_DEPTH_MM_MAX_VALUE ? 0.0f : raw * 0.001f;
      if (!(frame.depth.data()[i] > 0.0f && frame.depth.data()[i] < 10.0f)) frame.depth.data()[i] = 0.0f;
    }
    frame.colour = ColourImage(640, 480);
    std::memcpy(static_cast<void*>(frame.colour.data()), video_buffer_.data(), video_buffer_.size());
    return frame;
  }

  const SensorConfig& sensor() const override { return sensor_; }
  const std::string& sensorSource() const override { return sensor_source_; }
  const std::optional<Trajectory>& groundTruth() const override { return ground_truth_; }
  const std::string& name() const override { return spec_; }

 private:
  void close() {
    if (dev_) {
      freenect_stop_depth(dev_);
      freenect_stop_video(dev_);
      freenect_close_device(dev_);
      dev_ = nullptr;
    }
    if (ctx_) {
      freenect_shutdown(ctx_);
      ctx_ = nullptr;
    }
  }

  std::string spec_;
  LiveOptions options_;
  bool replay_ = false, replay_disparity_ = false, ended_ = false;
  freenect_context* ctx_ = nullptr;
  freenect_device* dev_ = nullptr;
  std::vector<std::uint16_t> depth_buffer_;
  std::vector<std::uint8_t> video_buffer_;
  bool depth_new_ = false, video_new_ = false;
  std::size_t count_ = 0;
  SensorConfig sensor_;
  std::string sensor_source_;
  std::optional<Trajectory> ground_truth_;
};

}  // namespace

std::unique_ptr<FrameSource> openFreenectSource(const std::string& spec, const LiveOptions& options) {
  return std::make_unique<FreenectFrameSource>(spec, options);
}

}  // namespace rgbdslam
