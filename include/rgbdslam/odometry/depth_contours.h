#pragma once
// 3-D contours of a depth image (seed 001 Sect. 3.2 "Feature extraction"): Sobel gradient of the depth,
// thresholded gradient norm, edge linking along the gradient's normal into pixel chains, and the chains'
// back-projection into 3-D curves with their arc length ||F|| (Eq. 2-3).
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/image.h"

namespace rgbdslam {

struct ContourOptions {
  /// An edge pixel's Sobel gradient norm (depth change per pixel, the 3x3 Sobel mask divided by 8) must exceed
  /// this fraction of its depth: relative, because the sensor's depth noise and the depth step of a slanted
  /// surface both grow with distance.
  float relative_gradient_threshold = 0.04f;
  int min_length_pixels = 12;    ///< shorter linked chains are dropped (noise specks)
  float max_link_jump = 0.05f;   ///< relative depth step across which two edge pixels are not linked
  int sample_spacing = 2;        ///< keep every n-th pixel of a chain as a scoring sample (1 = all) ...
  int max_samples = 1200;        ///< ... widening the spacing so that at most about this many remain (0 = no cap)
};

/// One scoring sample: a contour pixel and its camera-frame point, with the arc length it stands for.
struct ContourSample {
  int u = 0, v = 0;
  Eigen::Vector3f point = Eigen::Vector3f::Zero();
  float weight = 0.0f;  ///< arc length (m) this sample represents; the weights of a contour sum to its length
};

struct Contour {
  std::vector<ContourSample> samples;  ///< in order along the chain
  float arc_length = 0.0f;             ///< ||F||: 3-D length of the whole linked chain (m)
  int pixels = 0;                      ///< chain length in pixels before subsampling
};

struct DepthContours {
  int width = 0, height = 0;
  Image<std::uint8_t> edges;      ///< 1 on every pixel of a kept contour (the features of the distance map)
  std::vector<Contour> contours;  ///< longest first
  std::size_t sampleCount() const;
  double totalArcLength() const;
};

/// Sobel gradient norm of the depth per pixel in metres per pixel (mask / 8). An invalid neighbour takes the
/// depth found across the hole in its direction (so an object bordering a sensor shadow still has an edge on
/// its near side), else the centre's; pixels that are invalid themselves get 0.
Image<float> depthGradientNorm(const DepthImage& depth);

/// Contours of a depth image in metres (0 = invalid) seen by `camera` (ideal pinhole of that resolution).
/// Only the near side of a depth step is an edge (the far side is occluded differently from every viewpoint).
DepthContours extractDepthContours(const DepthImage& depth, const PinholeCamera& camera, const ContourOptions& options);

}  // namespace rgbdslam
