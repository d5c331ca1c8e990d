#include "rgbdslam/core/camera.h"

#include <Eigen/LU>
#include <cmath>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"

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

std::vector<std::string> sensorPresetNames() { return {"tum_fr1", "tum_fr2", "tum_fr3", "7scenes", "icl_nuim"}; }

namespace {
/// floor() without a libm call (the build does not assume SSE4.1); exact for the image coordinate range.
inline int floorInt(float x) {
  const int i = static_cast<int>(x);
  return i - (x < static_cast<float>(i));
}
}  // namespace

UndistortMap makeUndistortMap(const PinholeCamera& camera) {
  UndistortMap m;
  m.width = camera.width;
  m.height = camera.height;
  const std::size_t n = static_cast<std::size_t>(camera.width) * camera.height;
  m.map_u.resize(n), m.map_v.resize(n);
  m.depth_source.resize(n), m.colour_source.resize(n), m.colour_ax.resize(n), m.colour_ay.resize(n);
  const int W = camera.width, H = camera.height;
  parallelFor(0, camera.height, [&](int v) {
    for (int u = 0; u < camera.width; ++u) {
      const Eigen::Vector2d raw = camera.projectDistorted(camera.backproject(u, v, 1.0));
      const std::size_t i = static_cast<std::size_t>(v) * camera.width + u;
      const float mu = static_cast<float>(raw.x()), mv = static_cast<float>(raw.y());
      m.map_u[i] = mu, m.map_v[i] = mv;
      // Depth: the nearest raw pixel, rounding half away from zero (as std::lround).
      const int su = mu >= 0.0f ? static_cast<int>(mu + 0.5f) : -static_cast<int>(0.5f - mu);
      const int sv = mv >= 0.0f ? static_cast<int>(mv + 0.5f) : -static_cast<int>(0.5f - mv);
      m.depth_source[i] = (su >= 0 && sv >= 0 && su < W && sv < H) ? sv * W + su : -1;
      // Colour: the bilinear cell (x0, y0)-(x0 + 1, y0 + 1) and the weights of its far column / row.
      const int x0 = floorInt(mu), y0 = floorInt(mv);
      const bool inside = x0 >= 0 && y0 >= 0 && x0 + 1 < W && y0 + 1 < H;
      m.colour_source[i] = inside ? y0 * W + x0 : -1;
      m.colour_ax[i] = mu - float(x0), m.colour_ay[i] = mv - float(y0);
    }
  });
  return m;
}

namespace {
void checkMap(const char* what, int width, int height, const UndistortMap& map) {
  if (width != map.width || height != map.height)
    fail("{}: image is {}x{}, map is {}x{}", what, width, height, map.width, map.height);
  if (map.depth_source.size() != std::size_t(map.width) * map.height)
    fail("{}: the undistortion map was not made by makeUndistortMap", what);
}
}  // namespace

// Per-pixel bodies on plain data (gathers through the precomputed sources), called row by row.
DepthImage undistortDepth(const DepthImage& raw, const UndistortMap& map) {
  checkMap("undistortDepth", raw.width(), raw.height(), map);
  DepthImage out(map.width, map.height);
  const float* in = raw.data();
  parallelFor(0, map.height, [&](int v) {
    const std::size_t row = static_cast<std::size_t>(v) * map.width;
    const std::int32_t* src = map.depth_source.data() + row;
    float* o = out.data() + row;
    for (int u = 0; u < map.width; ++u) o[u] = src[u] >= 0 ? in[src[u]] : 0.0f;
  }, 16);
  return out;
}

ColourImage undistortColour(const ColourImage& raw, const UndistortMap& map) {
  checkMap("undistortColour", raw.width(), raw.height(), map);
  ColourImage out(map.width, map.height);
  const Rgb8* in = raw.data();
  const int W = raw.width();
  parallelFor(0, map.height, [&](int v) {
    const std::size_t row = static_cast<std::size_t>(v) * map.width;
    for (int u = 0; u < map.width; ++u) {
      const std::int32_t s = map.colour_source[row + u];
      if (s < 0) continue;
      const float ax = map.colour_ax[row + u], ay = map.colour_ay[row + u];
      const Rgb8 *top = in + s, *bottom = in + s + W;
      auto mix = [&](std::uint8_t Rgb8::*channel) {
        const float t = (1 - ax) * float(top[0].*channel) + ax * float(top[1].*channel);
        const float b = (1 - ax) * float(bottom[0].*channel) + ax * float(bottom[1].*channel);
        return static_cast<std::uint8_t>((1 - ay) * t + ay * b + 0.5f);  // >= 0: as std::lround
      };
      out[row + u] = {mix(&Rgb8::r), mix(&Rgb8::g), mix(&Rgb8::b)};
    }
  }, 16);
  return out;
}

}  // namespace rgbdslam
