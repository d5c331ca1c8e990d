#pragma once
// Pinhole intrinsics with the TUM/OpenCV radial-tangential distortion model (k1, k2, p1, p2, k3),
// the depth encoding of a sensor, and the built-in presets.
#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "rgbdslam/core/image.h"

namespace rgbdslam {

/// OpenCV's five-parameter radial-tangential model, on normalised image coordinates.
struct Distortion {
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;
  bool isZero() const { return k1 == 0 && k2 == 0 && p1 == 0 && p2 == 0 && k3 == 0; }
  /// Ideal normalised coordinates -> distorted normalised coordinates.
  Eigen::Vector2d distort(const Eigen::Vector2d& x) const;
  /// Inverse of distort() by fixed-point iteration (OpenCV's undistortPoints scheme).
  Eigen::Vector2d undistort(const Eigen::Vector2d& xd, int iterations = 20) const;
};

struct PinholeCamera {
  int width = 0;
  int height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  Distortion distortion;  ///< zero for ideal / already rectified images

  /// Ideal (undistorted) projection of a point in the camera frame (z forward) to pixels.
  Eigen::Vector2d project(const Eigen::Vector3d& p) const { return {fx * p.x() / p.z() + cx, fy * p.y() / p.z() + cy}; }
  /// Ideal back-projection of pixel (u, v) at depth z (metres, along the optical axis).
  Eigen::Vector3d backproject(double u, double v, double z) const {
    return {(u - cx) / fx * z, (v - cy) / fy * z, z};
  }
  /// Projection through the distortion model (pixel in the raw image).
  Eigen::Vector2d projectDistorted(const Eigen::Vector3d& p) const;
  /// Raw (distorted) pixel -> ideal pixel.
  Eigen::Vector2d undistortPixel(const Eigen::Vector2d& uv) const;
  /// Intrinsics of an image resampled by factor s (0.5 = half size), pixel centres kept consistent.
  PinholeCamera scaled(double s) const;
  /// The same intrinsics without distortion (for images already undistorted).
  PinholeCamera ideal() const {
    PinholeCamera c = *this;
    c.distortion = {};
    return c;
  }
  Eigen::Matrix3d K() const;
  bool valid() const { return width > 0 && height > 0 && fx > 0 && fy > 0; }
};

/// How a 16-bit depth image encodes metres.
struct DepthEncoding {
  double scale = 5000.0;                 ///< raw units per metre (TUM 5000, 7-Scenes 1000)
  std::vector<std::uint16_t> invalid{0};  ///< raw values that mean "no measurement"
  bool isInvalid(std::uint16_t raw) const {
    for (auto v : invalid)
      if (raw == v) return true;
    return false;
  }
};

/// Everything needed to turn a dataset's images into metric frames.
struct SensorConfig {
  std::string name = "custom";
  PinholeCamera camera;
  DepthEncoding depth;
  bool colour_registered = true;  ///< colour pixel (u, v) sees the same point as depth pixel (u, v)
};

/// Built-in presets: tum_fr1, tum_fr2, tum_fr3, 7scenes, icl_nuim. Throws Error for an unknown name.
SensorConfig sensorPreset(std::string_view name);
std::vector<std::string> sensorPresetNames();

/// Smallest and largest image side the pipeline accepts: below 32 pixels the coarsest pyramid level, the
/// filters' windows and the feature detectors have nothing to work on (OpenCV asserts instead of failing).
inline constexpr int kMinImageSide = 32;
inline constexpr int kMaxCameraSide = 16384;
/// Throws Error naming `source` (e.g. "camera file 'x/camera.yaml'") for a camera or depth encoding no sensor
/// has: non-finite numbers, a size outside [kMinImageSide, kMaxCameraSide], fx or fy not in (0, 1e6], a
/// principal point off the image by more than its size, a depth scale not in (0, 1e6].
void validateSensor(const SensorConfig& sensor, const std::string& source);

/// Precomputed per-pixel lookup from the ideal (undistorted) image to the raw image (of the same size). The
/// resampling passes derive each pixel's nearest raw pixel and bilinear cell from these coordinates (vector
/// arithmetic is cheaper than reading precomputed indices: the passes are bound by memory traffic).
struct UndistortMap {
  int width = 0, height = 0;
  std::vector<float> map_u, map_v;  ///< raw-image coordinates for each ideal pixel, within +/-1e6
};
UndistortMap makeUndistortMap(const PinholeCamera& camera);
/// Nearest-neighbour resampling (round half away from zero, as std::lround; 0 outside): never blends depths
/// across edges.
DepthImage undistortDepth(const DepthImage& raw, const UndistortMap& map);
/// Bilinear resampling for colour (black where the cell is not inside the raw image).
ColourImage undistortColour(const ColourImage& raw, const UndistortMap& map);
/// Both in one pass over the map, into reused buffers (the pipeline's per-frame call); `colour` may be empty,
/// and then `colour_out` is left as it is.
void undistortInto(const DepthImage& depth, const ColourImage& colour, const UndistortMap& map, DepthImage& depth_out,
                   ColourImage& colour_out);

}  // namespace rgbdslam
