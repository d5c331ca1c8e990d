#include "rgbdslam/core/camera.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"
#include "core/undistort_kernels.h"

namespace rgbdslam {

Eigen::Vector2d Distortion::distort(const Eigen::Vector2d& x) const {
  const double r2 = x.squaredNorm();
  const double radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const double xy = x.x() * x.y();
  return {x.x() * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x.x() * x.x()),
          x.y() * radial + p1 * (r2 + 2.0 * x.y() * x.y()) + 2.0 * p2 * xy};
}

Eigen::Vector2d Distortion::undistort(const Eigen::Vector2d& xd, int iterations) const {
  // Fixed-point iteration (OpenCV's scheme) gets close; Newton steps on distort(x) = xd polish it,
  // since the fixed point converges slowly in the corners of strongly distorted lenses.
  Eigen::Vector2d x = xd;
  for (int i = 0; i < iterations; ++i) {
    const double r2 = x.squaredNorm();
    const double radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    const double xy = x.x() * x.y();
    const Eigen::Vector2d tangential(2.0 * p1 * xy + p2 * (r2 + 2.0 * x.x() * x.x()),
                                     p1 * (r2 + 2.0 * x.y() * x.y()) + 2.0 * p2 * xy);
    x = (xd - tangential) / radial;
  }
  for (int i = 0; i < 3; ++i) {
    constexpr double h = 1e-7;
    Eigen::Matrix2d J;
    J.col(0) = (distort(x + Eigen::Vector2d(h, 0)) - distort(x - Eigen::Vector2d(h, 0))) / (2 * h);
    J.col(1) = (distort(x + Eigen::Vector2d(0, h)) - distort(x - Eigen::Vector2d(0, h))) / (2 * h);
    if (std::abs(J.determinant()) < 1e-12) break;
    x -= J.inverse() * (distort(x) - xd);
  }
  return x;
}

Eigen::Vector2d PinholeCamera::projectDistorted(const Eigen::Vector3d& p) const {
  const Eigen::Vector2d xd = distortion.distort({p.x() / p.z(), p.y() / p.z()});
  return {fx * xd.x() + cx, fy * xd.y() + cy};
}

Eigen::Vector2d PinholeCamera::undistortPixel(const Eigen::Vector2d& uv) const {
  const Eigen::Vector2d x = distortion.undistort({(uv.x() - cx) / fx, (uv.y() - cy) / fy});
  return {fx * x.x() + cx, fy * x.y() + cy};
}

PinholeCamera PinholeCamera::scaled(double s) const {
  PinholeCamera c = *this;
  c.width = static_cast<int>(std::lround(width * s));
  c.height = static_cast<int>(std::lround(height * s));
  c.fx = fx * s;
  c.fy = fy * s;
  // Pixel centres: u' + 0.5 = (u + 0.5) * s.
  c.cx = (cx + 0.5) * s - 0.5;
  c.cy = (cy + 0.5) * s - 0.5;
  return c;
}

Eigen::Matrix3d PinholeCamera::K() const {
  Eigen::Matrix3d k;
  k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return k;
}

namespace {
SensorConfig make(const char* name, double fx, double fy, double cx, double cy, Distortion d, double scale,
                  std::vector<std::uint16_t> invalid) {
  SensorConfig s;
  s.name = name;
  s.camera = {640, 480, fx, fy, cx, cy, d};
  s.depth.scale = scale;
  s.depth.invalid = std::move(invalid);
  return s;
}
}  // namespace

SensorConfig sensorPreset(std::string_view name) {
  // TUM values: https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats (colour camera calibration).
  if (name == "tum_fr1")
    return make("tum_fr1", 517.306408, 516.469215, 318.643040, 255.313989,
                {0.262383, -0.953104, -0.005358, 0.002628, 1.163314}, 5000.0, {0});
  if (name == "tum_fr2")
    return make("tum_fr2", 520.908620, 521.007327, 325.141442, 249.701764,
                {0.231222, -0.784899, -0.003257, -0.000105, 0.917205}, 5000.0, {0});
  if (name == "tum_fr3")  // fr3 images are already undistorted by TUM.
    return make("tum_fr3", 535.4, 539.2, 320.1, 247.6, {}, 5000.0, {0});
  if (name == "7scenes") {
    auto s = make("7scenes", 585.0, 585.0, 320.0, 240.0, {}, 1000.0, {0, 65535});
    s.colour_registered = false;
    return s;
  }
  if (name == "icl_nuim")  // ICL-NUIM renders: f = 481.2, -480 (we use the conventional positive fy).
    return make("icl_nuim", 481.20, 480.00, 319.50, 239.50, {}, 5000.0, {0});
  fail("unknown camera preset '{}' (known: tum_fr1, tum_fr2, tum_fr3, 7scenes, icl_nuim)", name);
}

void validateSensor(const SensorConfig& sensor, const std::string& source) {
  const PinholeCamera& c = sensor.camera;
  if (c.width < kMinImageSide || c.height < kMinImageSide || c.width > kMaxCameraSide || c.height > kMaxCameraSide)
    fail("{}: the image size {}x{} is outside {}..{} pixels per side (smaller images are too small for the "
         "tracker's image pyramid and filters)",
         source, c.width, c.height, kMinImageSide, kMaxCameraSide);
  for (const auto& [name, v] : {std::pair{"fx", c.fx}, {"fy", c.fy}})
    if (!std::isfinite(v) || !(v > 0) || v > 1e6) fail("{}: {} must be a finite focal length in (0, 1e6] pixels (got {})", source, name, v);
  if (!std::isfinite(c.cx) || c.cx < -c.width || c.cx > 2.0 * c.width)
    fail("{}: cx must be finite and within [-width, 2 width] (got {} for width {})", source, c.cx, c.width);
  if (!std::isfinite(c.cy) || c.cy < -c.height || c.cy > 2.0 * c.height)
    fail("{}: cy must be finite and within [-height, 2 height] (got {} for height {})", source, c.cy, c.height);
  const Distortion& d = c.distortion;
  for (double k : {d.k1, d.k2, d.p1, d.p2, d.k3})
    if (!std::isfinite(k)) fail("{}: the distortion coefficients must be finite (got {})", source, k);
  if (!std::isfinite(sensor.depth.scale) || !(sensor.depth.scale > 0) || sensor.depth.scale > 1e6)
    fail("{}: depth_scale must be in (0, 1e6] raw units per metre (got {})", source, sensor.depth.scale);
}

std::vector<std::string> sensorPresetNames() { return {"tum_fr1", "tum_fr2", "tum_fr3", "7scenes", "icl_nuim"}; }

UndistortMap makeUndistortMap(const PinholeCamera& camera) {
  UndistortMap m;
  m.width = camera.width;
  m.height = camera.height;
  const std::size_t n = static_cast<std::size_t>(camera.width) * camera.height;
  m.map_u.resize(n);
  m.map_v.resize(n);
  // Far outside any image, and still exact as an int (the passes convert the coordinates without range checks).
  constexpr double kFar = 1e6;
  const auto bounded = [&](double x) { return static_cast<float>(std::isfinite(x) ? std::clamp(x, -kFar, kFar) : -kFar); };
  parallelFor(0, camera.height, [&](int v) {
    for (int u = 0; u < camera.width; ++u) {
      const Eigen::Vector2d raw = camera.projectDistorted(camera.backproject(u, v, 1.0));
      const std::size_t i = static_cast<std::size_t>(v) * camera.width + u;
      m.map_u[i] = bounded(raw.x());
      m.map_v[i] = bounded(raw.y());
    }
  });
  return m;
}

namespace {
void checkSize(const char* what, int width, int height, const UndistortMap& map) {
  if (width != map.width || height != map.height)
    fail("{}: image is {}x{}, map is {}x{}", what, width, height, map.width, map.height);
}

/// The resampling of rows [0, height) with the given sources and outputs (null: that image is not resampled).
void resample(const UndistortMap& map, const float* depth, float* depth_out, const Rgb8* colour, Rgb8* colour_out) {
  parallelFor(0, map.height, [&](int v) {
    const std::size_t row = static_cast<std::size_t>(v) * map.width;
    const undistort_kernels::Row r{map.map_u.data() + row, map.map_v.data() + row, map.width, map.width, map.height,
                                   depth, depth_out ? depth_out + row : nullptr, colour,
                                   colour_out ? colour_out + row : nullptr};
    undistort_kernels::resampleRow(r);
  });
}
}  // namespace

DepthImage undistortDepth(const DepthImage& raw, const UndistortMap& map) {
  checkSize("undistortDepth", raw.width(), raw.height(), map);
  DepthImage out(map.width, map.height);
  resample(map, raw.data(), out.data(), nullptr, nullptr);
  return out;
}

ColourImage undistortColour(const ColourImage& raw, const UndistortMap& map) {
  checkSize("undistortColour", raw.width(), raw.height(), map);
  ColourImage out(map.width, map.height);
  resample(map, nullptr, nullptr, raw.data(), out.data());
  return out;
}

void undistortInto(const DepthImage& depth, const ColourImage& colour, const UndistortMap& map, DepthImage& depth_out,
                   ColourImage& colour_out) {
  checkSize("undistortInto (depth)", depth.width(), depth.height(), map);
  if (!colour.empty()) checkSize("undistortInto (colour)", colour.width(), colour.height(), map);
  if (&depth_out == &depth || &colour_out == &colour) fail("undistortInto: an output is its own source");
  depth_out.ensureSize(map.width, map.height);  // every pixel is written
  if (!colour.empty()) colour_out.ensureSize(map.width, map.height);
  resample(map, depth.data(), depth_out.data(), colour.empty() ? nullptr : colour.data(),
           colour.empty() ? nullptr : colour_out.data());
}

}  // namespace rgbdslam
