#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdio>
#include <chrono>
#include <filesystem>
#include <fstream>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/live_source.h"

namespace fs = std::filesystem;

namespace rgbdslam {

bool isFreenectSpec(const std::string& spec) { return spec.rfind("freenect://", 0) == 0; }
bool isOpenni2Spec(const std::string& spec) { return spec.rfind("openni2://", 0) == 0; }

double hostSeconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

SensorConfig kinectV1Nominal() {
  SensorConfig s;
  s.name = "kinect_v1_nominal";
  s.camera.width = 640;
  s.camera.height = 480;
  s.camera.fx = s.camera.fy = 525.0;
  s.camera.cx = 319.5;
  s.camera.cy = 239.5;
  s.depth.scale = 1000.0;
  s.depth.invalid = {0};
  return s;
}

#ifndef RGBDSLAM_HAVE_FREENECT
std::unique_ptr<FrameSource> openFreenectSource(const std::string& spec, const LiveOptions&) {
  fail("{}: rgbdslam was built without libfreenect (install libfreenect-dev, scripts/setup.sh, and rebuild)", spec);
}
#endif
#ifndef RGBDSLAM_HAVE_OPENNI2
std::unique_ptr<FrameSource> openOpenni2Source(const std::string& spec, const LiveOptions&) {
  fail("{}: rgbdslam was built without OpenNI2 (install libopenni2-dev, scripts/setup.sh, and rebuild)", spec);
}
#endif

std::size_t writeFakenectDump(FrameSource& source, const std::string& dir, std::size_t max_frames) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) fail("fakenect dump {}: cannot create the folder: {}", dir, ec.message());
  const std::string index_path = (fs::path(dir) / "INDEX.txt").string();
  std::ofstream index(index_path);
  if (!index) fail("fakenect dump {}: cannot write {}", dir, index_path);
  std::size_t n = 0;
  double last_time = -1.0;
  while (max_frames == 0 || n < max_frames) {
    std::optional<RgbdFrame> frame = source.next();
    if (!frame) break;
    if (frame->depth.width() != 640 || frame->depth.height() != 480 || frame->colour.width() != 640 ||
        frame->colour.height() != 480)
      fail("fakenect dump {}: frame {} of {} is {}x{} (colour {}x{}); a Kinect dump must be 640x480", dir,
           frame->index, source.name(), frame->depth.width(), frame->depth.height(), frame->colour.width(),
           frame->colour.height());
    // fakenect sleeps by the difference of consecutive record times: keep them increasing.
    double t = frame->timestamp;
    if (t <= last_time) t = last_time + 1e-3;
    last_time = t + 1e-6;
    char depth_name[96], rgb_name[96];
    std::snprintf(depth_name, sizeof depth_name, "d-%.6f-%u.pgm", t, static_cast<unsigned>(n));
    std::snprintf(rgb_name, sizeof rgb_name, "r-%.6f-%u.ppm", t + 1e-6, static_cast<unsigned>(n));
    {
      std::string bytes = "P5 640 480 65535\n";
      bytes.reserve(bytes.size() + 640 * 480 * 2);
      for (int v = 0; v < 480; ++v) {
        const float* row = frame->depth.row(v);
        for (int u = 0; u < 640; ++u) {
          const double mm = std::round(static_cast<double>(row[u]) * 1000.0);
          const std::uint16_t raw = mm >= 1.0 && mm <= 10000.0 ? static_cast<std::uint16_t>(mm) : 0;
          bytes.push_back(static_cast<char>(raw & 0xff));  // little-endian: libfreenect's in-memory layout
          bytes.push_back(static_cast<char>(raw >> 8));
        }
      }
      std::ofstream f(fs::path(dir) / depth_name, std::ios::binary);
      f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
      if (!f) fail("fakenect dump {}: cannot write {}", dir, depth_name);
    }
    {
      std::string bytes = "P6 640 480 255\n";
      bytes.reserve(bytes.size() + 640 * 480 * 3);
      for (int v = 0; v < 480; ++v) {
        const Rgb8* row = frame->colour.row(v);
        for (int u = 0; u < 640; ++u) {
          bytes.push_back(static_cast<char>(row[u].r));
          bytes.push_back(static_cast<char>(row[u].g));
          bytes.push_back(static_cast<char>(row[u].b));
        }
      }
      std::ofstream f(fs::path(dir) / rgb_name, std::ios::binary);
      f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
      if (!f) fail("fakenect dump {}: cannot write {}", dir, rgb_name);
    }
    index << depth_name << "\n" << rgb_name << "\n";
    ++n;
  }
  index.close();
  if (!index) fail("fakenect dump {}: cannot write {}", dir, index_path);
  // Tells the freenect source that depth is registered millimetres (fakenect-record dumps hold 11-bit disparity).
  std::ofstream marker(fs::path(dir) / "rgbdslam_dump.txt");
  marker << "written by rgbdslam convert --to-fakenect from " << source.name()
         << "\ndepth: registered, millimetres, 16-bit little-endian\ncolour: RGB\n";
  if (!marker) fail("fakenect dump {}: cannot write rgbdslam_dump.txt", dir);
  if (n == 0) fail("fakenect dump {}: {} has no frames", dir, source.name());
  spdlog::info("fakenect dump {}: {} frames from {}", dir, n, source.name());
  return n;
}

}  // namespace rgbdslam
