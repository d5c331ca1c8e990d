#include "rgbdslam/io/bag_source.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <stdexcept>

#include "rgbdslam/core/error.h"
#include "ros_bag_raw.h"

namespace rgbdslam {
namespace {

std::string parentNamespace(const std::string& topic) {
  const auto slash = topic.find_last_of('/');
  return slash == std::string::npos ? std::string() : topic.substr(0, slash);
}

std::string listTopics(const std::map<std::string, std::string>& topics) {
  if (topics.empty()) return "none";
  std::string s;
  for (const auto& [topic, type] : topics) s += (s.empty() ? "" : ", ") + topic + " (" + type + ")";
  return s;
}

bool isColourEncoding(const std::string& e) { return e == "rgb8" || e == "bgr8"; }
bool isDepthEncoding(const std::string& e) { return e == "32FC1" || e == "16UC1" || e == "mono16"; }

SensorConfig sensorFromCameraInfo(const rosraw::CameraInfo& info, const std::string& where) {
  SensorConfig s;
  s.name = "camera_info";
  s.camera.width = static_cast<int>(info.width);
  s.camera.height = static_cast<int>(info.height);
  s.camera.fx = info.K[0];
  s.camera.fy = info.K[4];
  s.camera.cx = info.K[2];
  s.camera.cy = info.K[5];
  if (!s.camera.valid())
    fail("{}: no usable intrinsics (width {}, height {}, K = [{}]); give the camera with --camera", where,
         info.width, info.height, fmt::join(info.K, ", "));
  const auto& d = info.D;
  const bool all_zero = std::all_of(d.begin(), d.end(), [](double v) { return v == 0.0; });
  if (!d.empty() && !all_zero) {
    if (info.distortion_model != "plumb_bob" && info.distortion_model != "rational_polynomial")
      fail("{}: distortion model '{}' is not supported (plumb_bob: k1 k2 p1 p2 k3)", where, info.distortion_model);
    if (info.distortion_model == "rational_polynomial" &&
        std::any_of(d.begin() + std::min<std::size_t>(5, d.size()), d.end(), [](double v) { return v != 0.0; }))
      fail("{}: rational_polynomial distortion with k4..k6 != 0 is not supported", where);
    double k[5] = {0, 0, 0, 0, 0};
    for (std::size_t i = 0; i < std::min<std::size_t>(5, d.size()); ++i) k[i] = d[i];
    s.camera.distortion = {k[0], k[1], k[2], k[3], k[4]};
  }
  return s;
}

}  // namespace

bool isBagSpec(const std::string& spec) {
  return spec.size() > 4 && spec.compare(spec.size() - 4, 4, ".bag") == 0;
}

struct BagFrameSource::Impl {
  std::unique_ptr<rosraw::BagReader> reader;
  std::vector<std::size_t> rgb, depth;  ///< reader handles of the associated messages, frame order
  std::vector<std::pair<double, double>> stamps;
  BagOptions options;
};

BagFrameSource::BagFrameSource(const std::string& path, const BagOptions& options)
    : impl_(std::make_unique<Impl>()), path_(path) {
  impl_->options = options;
  if (!std::filesystem::is_regular_file(path)) fail("bag {} not found", path);
  std::map<std::string, std::string> topics;  // what the bag holds, for the errors below
  try {
    impl_->reader = std::make_unique<rosraw::BagReader>(path);
    topics = impl_->reader->topics();
  } catch (const std::exception& e) {
    fail("bag {}: cannot open: {}", path, e.what());
  }
  auto requireTopic = [&](const std::string& topic, const std::string& type, const std::string& what) {
    const auto it = topics.find(topic);
    if (it == topics.end())
      fail("bag {}: no {} topic {} (topics found: {}); name it with --{}-topic", path, what, topic,
           listTopics(topics), what == "colour" ? "rgb" : "depth");
    if (it->second != type) fail("bag {}: topic {} is {}, expected {}", path, topic, it->second, type);
  };
  requireTopic(options.rgb_topic, "sensor_msgs/Image", "colour");
  requireTopic(options.depth_topic, "sensor_msgs/Image", "depth");

  // Camera: --camera, else camera_info.
  if (!options.camera.empty()) {
    sensor_ = resolveCamera(options.camera);
    sensor_source_ = "--camera " + options.camera;
  } else {
    std::vector<std::string> candidates;
    if (!options.camera_info_topic.empty()) {
      candidates.push_back(options.camera_info_topic);
    } else {
      candidates.push_back(parentNamespace(options.rgb_topic) + "/camera_info");
      candidates.push_back(parentNamespace(options.depth_topic) + "/camera_info");
    }
    std::optional<rosraw::CameraInfo> info;
    std::string found;
    for (const auto& topic : candidates) {
      const auto it = topics.find(topic);
      if (it == topics.end() || it->second != "sensor_msgs/CameraInfo") continue;
      try {
        info = impl_->reader->firstCameraInfo(topic);
      } catch (const std::exception& e) {
        fail("bag {}: cannot read {}: {}", path, topic, e.what());
      }
      if (info) {
        found = topic;
        break;
      }
    }
    if (!info)
      fail("bag {}: no camera_info (looked for {}; topics found: {}); give the camera with --camera", path,
           fmt::join(candidates, ", "), listTopics(topics));
    sensor_ = sensorFromCameraInfo(*info, "bag " + path + ": " + found);
    sensor_source_ = "camera_info " + found;
  }

  // Pass 1: every image's header stamp (the pixels are read from disk but neither decoded nor kept).
  std::vector<std::size_t> rgb_all, depth_all;
  std::vector<double> rgb_t, depth_t;
  try {
    impl_->reader->scanStamps(options.rgb_topic, options.depth_topic, [&](bool is_rgb, double t, std::size_t handle) {
      if (is_rgb) rgb_all.push_back(handle), rgb_t.push_back(t);
      else depth_all.push_back(handle), depth_t.push_back(t);
    });
  } catch (const std::exception& e) {
    fail("bag {}: reading {} and {} failed: {}", path, options.rgb_topic, options.depth_topic, e.what());
  }
  if (rgb_all.empty()) fail("bag {}: topic {} has no messages", path, options.rgb_topic);
  if (depth_all.empty()) fail("bag {}: topic {} has no messages", path, options.depth_topic);
  // Stamp order (a bag is ordered by receive time, which may differ from the header stamps).
  auto sortByStamp = [](std::vector<std::size_t>& handles, std::vector<double>& t) {
    std::vector<std::size_t> order(t.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return t[a] < t[b]; });
    std::vector<std::size_t> h2;
    std::vector<double> t2;
    for (std::size_t i : order) h2.push_back(handles[i]), t2.push_back(t[i]);
    handles.swap(h2);
    t.swap(t2);
  };
  sortByStamp(rgb_all, rgb_t);
  sortByStamp(depth_all, depth_t);
  const auto pairs = associateStamps(rgb_t, depth_t, 0.0, options.max_difference);  // as for rgb.txt/depth.txt
  if (pairs.empty())
    fail("bag {}: no colour message on {} has a depth message on {} within {} s ({} colour, {} depth messages)",
         path, options.rgb_topic, options.depth_topic, options.max_difference, rgb_t.size(), depth_t.size());
  for (const auto& [a, b] : pairs) {
    impl_->rgb.push_back(rgb_all[a]);
    impl_->depth.push_back(depth_all[b]);
    impl_->stamps.emplace_back(rgb_t[a], depth_t[b]);
  }
  // The encodings, from the first pair; load() checks every later message against them.
  rosraw::Image first_rgb, first_depth;
  try {
    first_rgb = impl_->reader->readImage(impl_->rgb.front());
    first_depth = impl_->reader->readImage(impl_->depth.front());
  } catch (const std::exception& e) {
    fail("bag {}: cannot read the first frame: {}", path, e.what());
  }
  if (!isColourEncoding(first_rgb.encoding))
    fail("bag {}: colour topic {} has encoding '{}', expected rgb8 or bgr8", path, options.rgb_topic,
         first_rgb.encoding);
  if (!isDepthEncoding(first_depth.encoding))
    fail("bag {}: depth topic {} has encoding '{}', expected 32FC1 (metres) or 16UC1 (millimetres)", path,
         options.depth_topic, first_depth.encoding);
  depth_encoding_ = first_depth.encoding == "32FC1" ? "32FC1" : "16UC1";
  sensor_.depth.scale = depth_encoding_ == "32FC1" ? 5000.0 : 1000.0;  // raw units when written as a TUM folder
  sensor_.depth.invalid = {0};
  if (!options.groundtruth.empty()) ground_truth_ = readTumTrajectory(options.groundtruth);
  spdlog::info("bag {}: {} colour and {} depth messages, {} associated pairs, depth {}, camera from {}", path,
               rgb_t.size(), depth_t.size(), pairs.size(), depth_encoding_, sensor_source_);
}

BagFrameSource::~BagFrameSource() = default;

std::size_t BagFrameSource::size() const { return impl_->rgb.size(); }

std::pair<double, double> BagFrameSource::stamps(std::size_t i) const { return impl_->stamps.at(i); }

RgbdFrame BagFrameSource::load(std::size_t i) const {
  if (i >= size()) fail("bag {}: frame {} out of range ({} frames)", path_, i, size());
  const BagOptions& o = impl_->options;
  rosraw::Image rgb, depth;
  try {
    rgb = impl_->reader->readImage(impl_->rgb[i]);
    depth = impl_->reader->readImage(impl_->depth[i]);
  } catch (const std::exception& e) {
    fail("bag {}: frame {}: cannot read a message: {}", path_, i, e.what());
  }
  const int w = sensor_.camera.width, h = sensor_.camera.height;
  auto checkSize = [&](const rosraw::Image& m, const std::string& topic, std::size_t bytes_per_pixel) {
    if (static_cast<int>(m.width) != w || static_cast<int>(m.height) != h)
      fail("bag {}: {} message {} is {}x{}, the camera ({}) is {}x{}", path_, topic, i, m.width, m.height,
           sensor_source_, w, h);
    if (m.step < m.width * bytes_per_pixel || m.data.size() < static_cast<std::size_t>(m.step) * m.height)
      fail("bag {}: {} message {} is truncated (step {}, {} bytes for {}x{})", path_, topic, i, m.step,
           m.data.size(), m.width, m.height);
  };
  RgbdFrame frame;
  frame.index = static_cast<int>(i);
  frame.timestamp = impl_->stamps[i].first;
  if (!isColourEncoding(rgb.encoding))
    fail("bag {}: colour topic {} message {} has encoding '{}', expected rgb8 or bgr8", path_, o.rgb_topic, i,
         rgb.encoding);
  checkSize(rgb, o.rgb_topic, 3);
  frame.colour = ColourImage(w, h);
  const bool bgr = rgb.encoding == "bgr8";
  for (int v = 0; v < h; ++v) {
    const std::uint8_t* src = rgb.data.data() + static_cast<std::size_t>(v) * rgb.step;
    Rgb8* dst = frame.colour.row(v);
    for (int u = 0; u < w; ++u, src += 3) dst[u] = bgr ? Rgb8{src[2], src[1], src[0]} : Rgb8{src[0], src[1], src[2]};
  }
  const std::string enc = depth.encoding == "mono16" ? "16UC1" : depth.encoding;
  if (enc != depth_encoding_)
    fail("bag {}: depth topic {} message {} has encoding '{}', earlier ones {}", path_, o.depth_topic, i,
         depth.encoding, depth_encoding_);
  frame.depth = DepthImage(w, h);
  const bool swap = depth.bigendian;  // this machine is little-endian (x86-64)
  if (enc == "32FC1") {
    checkSize(depth, o.depth_topic, 4);
    for (int v = 0; v < h; ++v) {
      const std::uint8_t* src = depth.data.data() + static_cast<std::size_t>(v) * depth.step;
      float* dst = frame.depth.row(v);
      for (int u = 0; u < w; ++u, src += 4) {
        std::uint8_t b[4] = {src[0], src[1], src[2], src[3]};
        if (swap) std::swap(b[0], b[3]), std::swap(b[1], b[2]);
        float d;
        std::memcpy(&d, b, 4);
        dst[u] = std::isfinite(d) && d > 0.0f ? d : 0.0f;  // NaN (and inf, <= 0) = no measurement
      }
    }
  } else {
    checkSize(depth, o.depth_topic, 2);
    for (int v = 0; v < h; ++v) {
      const std::uint8_t* src = depth.data.data() + static_cast<std::size_t>(v) * depth.step;
      float* dst = frame.depth.row(v);
      for (int u = 0; u < w; ++u, src += 2) {
        const std::uint16_t raw = swap ? static_cast<std::uint16_t>(src[0] << 8 | src[1])
                                       : static_cast<std::uint16_t>(src[1] << 8 | src[0]);
        dst[u] = raw == 0 ? 0.0f : raw * 0.001f;
      }
    }
  }
  return frame;
}

// ---------------------------------------------------------------------------------------------------------------

struct BagWriter::Impl {
  std::unique_ptr<rosraw::BagWriter> bag;
  std::string path;
  SensorConfig sensor;
  BagOptions options;
  bool depth_mm = false;
  std::string frame_id;
  std::uint32_t seq = 0;
};

BagWriter::BagWriter(const std::string& path, const SensorConfig& sensor, const BagOptions& options, bool depth_mm,
                     std::string frame_id)
    : impl_(std::make_unique<Impl>()) {
  impl_->path = path;
  impl_->sensor = sensor;
  impl_->options = options;
  impl_->depth_mm = depth_mm;
  impl_->frame_id = std::move(frame_id);
  try {
    impl_->bag = std::make_unique<rosraw::BagWriter>(path);
  } catch (const std::exception& e) {
    fail("bag {}: cannot create: {}", path, e.what());
  }
}

BagWriter::~BagWriter() = default;

void BagWriter::close() {
  if (!impl_->bag) return;
  try {
    impl_->bag->close();
  } catch (const std::exception& e) {
    fail("bag {}: closing failed: {}", impl_->path, e.what());
  }
  impl_->bag.reset();
}

void BagWriter::write(const RgbdFrame& frame, double depth_timestamp) {
  if (!impl_->bag) fail("bag {}: written after close", impl_->path);
  const PinholeCamera& cam = impl_->sensor.camera;
  const int w = frame.depth.width(), h = frame.depth.height();
  if (frame.colour.empty()) fail("bag {}: frame {} has no colour", impl_->path, frame.index);
  if (w != cam.width || h != cam.height || frame.colour.width() != w || frame.colour.height() != h)
    fail("bag {}: frame {} is {}x{} (colour {}x{}), the camera is {}x{}", impl_->path, frame.index, w, h,
         frame.colour.width(), frame.colour.height(), cam.width, cam.height);
  rosraw::CameraInfo info;
  info.width = w;
  info.height = h;
  info.frame_id = impl_->frame_id;
  info.distortion_model = "plumb_bob";
  const Distortion& d = cam.distortion;
  info.D = {d.k1, d.k2, d.p1, d.p2, d.k3};
  info.K = {cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1};

  rosraw::Image rgb;
  rgb.stamp = frame.timestamp;
  rgb.frame_id = impl_->frame_id;
  rgb.width = w;
  rgb.height = h;
  rgb.encoding = "rgb8";
  rgb.step = 3 * w;
  rgb.data.resize(static_cast<std::size_t>(rgb.step) * h);
  for (int v = 0; v < h; ++v) {
    const Rgb8* src = frame.colour.row(v);
    std::uint8_t* dst = rgb.data.data() + static_cast<std::size_t>(v) * rgb.step;
    for (int u = 0; u < w; ++u) dst[3 * u] = src[u].r, dst[3 * u + 1] = src[u].g, dst[3 * u + 2] = src[u].b;
  }
  rosraw::Image depth;
  depth.stamp = depth_timestamp;
  depth.frame_id = impl_->frame_id;  // registered to colour
  depth.width = w;
  depth.height = h;
  if (impl_->depth_mm) {
    depth.encoding = "16UC1";
    depth.step = 2 * w;
    depth.data.resize(static_cast<std::size_t>(depth.step) * h);
    for (int v = 0; v < h; ++v) {
      const float* src = frame.depth.row(v);
      std::uint8_t* dst = depth.data.data() + static_cast<std::size_t>(v) * depth.step;
      for (int u = 0; u < w; ++u) {
        const double mm = std::round(static_cast<double>(src[u]) * 1000.0);
        const std::uint16_t raw = mm >= 1.0 && mm <= 65535.0 ? static_cast<std::uint16_t>(mm) : 0;
        dst[2 * u] = raw & 0xff, dst[2 * u + 1] = raw >> 8;
      }
    }
  } else {
    depth.encoding = "32FC1";
    depth.step = 4 * w;
    depth.data.resize(static_cast<std::size_t>(depth.step) * h);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (int v = 0; v < h; ++v) {
      const float* src = frame.depth.row(v);
      std::uint8_t* dst = depth.data.data() + static_cast<std::size_t>(v) * depth.step;
      for (int u = 0; u < w; ++u) {
        const float m = src[u] > 0.0f ? src[u] : nan;
        std::memcpy(dst + 4 * u, &m, 4);
      }
    }
  }
  const std::string rgb_info = parentNamespace(impl_->options.rgb_topic) + "/camera_info";
  const std::string depth_info = parentNamespace(impl_->options.depth_topic) + "/camera_info";
  try {
    impl_->bag->write(impl_->options.rgb_topic, rgb, impl_->seq);
    info.stamp = rgb.stamp;
    impl_->bag->write(rgb_info, info, impl_->seq);
    impl_->bag->write(impl_->options.depth_topic, depth, impl_->seq);
    info.stamp = depth.stamp;
    if (depth_info != rgb_info) impl_->bag->write(depth_info, info, impl_->seq);
  } catch (const std::exception& e) {
    fail("bag {}: write failed: {}", impl_->path, e.what());
  }
  ++impl_->seq;
}

}  // namespace rgbdslam
