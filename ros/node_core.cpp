#include "node_core.h"

#include <Eigen/Geometry>
#include <atomic>
#include <condition_variable>
#include <mutex>
#include <stdexcept>
#include <thread>

#include "rgbdslam/backend/bounded_queue.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/io/ply.h"
#include "rgbdslam/mapping/voxel_memory.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/pipeline/slam.h"

namespace rgbdslam::node {

struct Core::Impl {
  RunOptions options;
  BoundedQueue<Frame> queue;
  std::unique_ptr<Slam> slam;
  mutable std::mutex slam_mutex;  ///< the worker's process() vs mapCloud/saveMesh/reset
  std::thread worker;
  std::function<void(const Pose&)> on_pose;
  std::atomic<std::size_t> received{0}, processed{0}, dropped{0}, failures{0};
  std::atomic<bool> started{false}, stopped{false};
  explicit Impl(std::size_t capacity) : queue(capacity) {}
};

Core::Core(const std::vector<std::pair<std::string, std::string>>& documents, std::size_t queue_size)
    : impl_(std::make_unique<Impl>(std::max<std::size_t>(1, queue_size))) {
  try {
    for (const auto& [yaml, source] : documents) applyYamlConfig(yaml, source, impl_->options);
  } catch (const Error& e) {
    throw std::runtime_error(e.what());
  }
}

Core::~Core() { stop(); }

bool Core::started() const { return impl_->started; }

void Core::start(const Camera& c) {
  if (impl_->started) return;
  SensorConfig sensor;
  sensor.name = "camera_info";
  sensor.camera.width = c.width;
  sensor.camera.height = c.height;
  sensor.camera.fx = c.fx;
  sensor.camera.fy = c.fy;
  sensor.camera.cx = c.cx;
  sensor.camera.cy = c.cy;
  sensor.camera.distortion = {c.distortion[0], c.distortion[1], c.distortion[2], c.distortion[3], c.distortion[4]};
  if (!sensor.camera.valid()) throw std::runtime_error("camera_info has no usable intrinsics");
  try {
    impl_->slam = std::make_unique<Slam>(sensor, slamOptions(impl_->options));  // undistorts, once, in the facade
  } catch (const Error& e) {
    throw std::runtime_error(e.what());
  }
  // The first frames of a live camera should not pay page faults either (issue 13).
  prefaultFrameHeap(frameHeapPrefaultBytes(impl_->options, c.width, c.height));
  if (const std::size_t voxel_bytes = voxelPrefaultBytes(impl_->options); voxel_bytes > 0) prefaultVoxelMemory(voxel_bytes);
  impl_->started = true;
  impl_->worker = std::thread([this] {
    while (std::optional<Frame> f = impl_->queue.pop()) {
      RgbdFrame frame;
      frame.index = static_cast<int>(impl_->processed.load());
      frame.timestamp = f->stamp;
      frame.depth = DepthImage(f->width, f->height);
      std::copy(f->depth.begin(), f->depth.end(), frame.depth.data());
      if (!f->rgb.empty()) {
        frame.colour = ColourImage(f->width, f->height);
        for (std::size_t i = 0; i < static_cast<std::size_t>(f->width) * f->height; ++i)
          frame.colour.data()[i] = Rgb8{f->rgb[3 * i], f->rgb[3 * i + 1], f->rgb[3 * i + 2]};
      }
      FrameResult r;
      {
        std::lock_guard lock(impl_->slam_mutex);
        r = impl_->slam->process(std::move(frame));
      }
      ++impl_->processed;
      if (!r.tracked) ++impl_->failures;
      if (impl_->on_pose) {
        Pose p;
        p.stamp = r.timestamp;
        p.index = r.index;
        p.tracked = r.tracked;
        const Eigen::Vector3d t = r.T_world_cam.translation();
        const Eigen::Quaterniond q(r.T_world_cam.rotation());
        p.t = {t.x(), t.y(), t.z()};
        p.q = {q.x(), q.y(), q.z(), q.w()};
        impl_->on_pose(p);
      }
    }
  });
}

bool Core::push(Frame frame) {
  ++impl_->received;
  if (!impl_->started || !impl_->queue.tryPush(frame)) {
    ++impl_->dropped;
    return false;
  }
  return true;
}

void Core::onPose(std::function<void(const Pose&)> callback) { impl_->on_pose = std::move(callback); }

void Core::mapCloud(std::vector<std::array<float, 3>>& xyz, std::vector<std::array<std::uint8_t, 3>>& rgb) {
  xyz.clear();
  rgb.clear();
  if (!impl_->started) return;
  TriangleMesh mesh;
  {
    std::lock_guard lock(impl_->slam_mutex);
    mesh = impl_->slam->mesh();
  }
  xyz.reserve(mesh.vertices.size());
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Eigen::Vector3f& v = mesh.vertices[i];
    xyz.push_back({v.x(), v.y(), v.z()});
    const Rgb8 c = i < mesh.colours.size() ? mesh.colours[i] : Rgb8{200, 200, 200};
    rgb.push_back({c.r, c.g, c.b});
  }
}

bool Core::saveMesh(const std::string& path, std::string& message) {
  if (!impl_->started) {
    message = "no frame processed yet";
    return false;
  }
  try {
    TriangleMesh mesh;
    {
      std::lock_guard lock(impl_->slam_mutex);
      mesh = impl_->slam->mesh();
    }
    writePly(path, mesh);
    message = "wrote " + std::to_string(mesh.vertices.size()) + " vertices, " +
              std::to_string(mesh.triangles.size()) + " triangles to " + path;
    return true;
  } catch (const std::exception& e) {
    message = e.what();
    return false;
  }
}

void Core::reset() {
  if (!impl_->started) return;
  std::lock_guard lock(impl_->slam_mutex);
  impl_->slam->reset();
}

void Core::stop() {
  if (impl_->stopped.exchange(true)) return;
  impl_->queue.close();
  if (impl_->worker.joinable()) impl_->worker.join();
}

Stats Core::stats() const {
  return {impl_->received, impl_->processed, impl_->dropped, impl_->failures};
}

std::string Core::trackerName() const {
  if (!impl_->started) return impl_->options.tracker.name;
  std::lock_guard lock(impl_->slam_mutex);
  return impl_->slam->trackerName();
}

}  // namespace rgbdslam::node
