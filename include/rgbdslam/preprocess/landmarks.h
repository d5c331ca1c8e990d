#pragma once
// ICP landmark extraction (seed 000, Sect. 3.1 "Landmark Extraction"): back-project the valid depth
// pixels with their normalised colour (Eq. 2), drop a band at the border of the sensor domain (points
// there are the ones most likely to leave the view between frames), optionally keep only the foreground
// nearer than a depth threshold (object scanning, Sect. 3.1 / 5.1), then subsample to N landmarks
// (Sect. 5.1 default: N = 16384, 10 % edge clipping).
#include <cstdint>
#include <string>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/image.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/preprocess/frame_pyramid.h"

namespace rgbdslam {

struct LandmarkOptions {
  int count = 16384;             ///< N; 0 keeps every candidate
  /// Size of the fixed (reference) set the frame-to-frame trackers search; 0 = count. A denser fixed set
  /// than the moving one removes most of point-to-point ICP's sampling bias: two independent samples of a
  /// surface never hold the same points, so each nearest neighbour is off by about the sample spacing.
  int reference_count = 0;
  double border_fraction = 0.10;  ///< band clipped on each side, as a fraction of width (left/right) and height
  /// "random" (N distinct candidates drawn with seed), "uniform" (spatial grid) or "normal-space" (Rusinkiewicz &
  /// Levoy 2001: the candidates binned by normal direction, the bins drawn in turn, each at random with seed, so
  /// that the few points on minority orientations constrain the motion as much as the dominant planes; needs
  /// the normal map)
  std::string sampling = "random";
  std::uint64_t seed = 1;          ///< for "random"; the same seed gives the same landmarks
  float foreground_depth = 0.0f;   ///< > 0: keep only points with depth < this (metres); 0 = whole scene
};

/// Structure of arrays, one entry per landmark, in raster order of the pixels they came from.
struct Landmarks {
  std::vector<float> x, y, z;  ///< camera-frame position, metres (m_g)
  std::vector<float> r, g, b;  ///< normalised RGB, r + g + b = 1 (m_p, Eq. 2)
  std::vector<int> u, v;       ///< source pixel
  std::size_t size() const { return x.size(); }
  bool empty() const { return x.empty(); }
};

/// Throws Error naming the option for count < 0, border_fraction outside [0, 0.5), an unknown sampling,
/// a negative or non-finite foreground_depth.
void validate(const LandmarkOptions& options);

/// Landmarks of a depth image (metres, 0 = invalid) with its registered colour image. camera: the ideal
/// pinhole of these images (undistort them first); its size must be the depth's. colour may be empty
/// (every landmark then gets the grey chromaticity 1/3, 1/3, 1/3) and otherwise must have the depth's size.
/// Returns exactly min(N, candidates) landmarks (all candidates when N = 0).
/// normals: the depth's normal map (zero = no normal), read by "normal-space" sampling only (Error without it).
Landmarks extractLandmarks(const DepthImage& depth, const ColourImage& colour, const PinholeCamera& camera,
                           const LandmarkOptions& options = {}, const NormalMap* normals = nullptr);
inline Landmarks extractLandmarks(const RgbdFrame& frame, const PinholeCamera& camera,
                                  const LandmarkOptions& options = {}) {
  return extractLandmarks(frame.depth, frame.colour, camera, options);
}

/// Row-major size() x 6 rows for the 6-D nearest-neighbour search, scaled so that the squared Euclidean
/// distance of two rows is exactly Eq. 4's (1 - alpha) |f_g - m_g|^2 + alpha |f_p - m_p|^2:
///   [sqrt(1 - alpha) x, sqrt(1 - alpha) y, sqrt(1 - alpha) z, sqrt(alpha) r, sqrt(alpha) g, sqrt(alpha) b].
/// alpha = 0 gives the geometric distance Eq. 3. length_unit: metres per unit of the geometric part (Eq. 4 is not
/// unit-free: seed 000 measures f_g - m_g in millimetres, length_unit = 0.001; 1 = metres); the rows' geometric
/// coordinates are then sqrt(1 - alpha) x / length_unit. Throws Error for alpha outside [0, 1] or a
/// non-positive length_unit.
std::vector<float> packPhotogeometric(const Landmarks& landmarks, float alpha, float length_unit = 1.0f);

}  // namespace rgbdslam
