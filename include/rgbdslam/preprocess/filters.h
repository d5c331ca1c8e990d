#pragma once
// Edge-preserving denoising of the raw depth and colour images before back-projection (seed 000,
// Sect. 3.1 and 4.1: "guided image filtering [18] or median filtering" reduce sensor noise and
// quantisation; Sect. 5.1's default is a median on the geometry and guided filters on both channels).
//
// Depth conventions (core/image.h): metres, 0 = invalid. Every depth filter uses only valid pixels and
// leaves invalid pixels invalid (it never fills holes). Colour filters work on Rgb8 and round back to 8 bit.
#include <string>

#include "rgbdslam/core/image.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/preprocess/frame_pyramid.h"  // BilateralOptions, bilateralFilterDepth

namespace rgbdslam {

// ---- Median ---------------------------------------------------------------------------------------------

/// size x size median (size odd, 3..11). Of the valid pixels in the window the lower median is taken
/// (element (n - 1) / 2 of the sorted values): an actual measurement, so two surfaces meeting in a window
/// never produce a depth between them, which the mean of the two middle values would.
DepthImage medianFilterDepth(const DepthImage& depth, int size);
/// Per-channel (marginal) median; windows are clipped at the image border.
ColourImage medianFilterColour(const ColourImage& colour, int size);

// ---- Bilateral ------------------------------------------------------------------------------------------

// Depth: bilateralFilterDepth (frame_pyramid.h), the KinectFusion filter.

struct ColourBilateralOptions {
  int radius = 2;               ///< window half-size in pixels (0 disables the filter)
  float sigma_space = 2.0f;     ///< pixels
  float sigma_colour = 20.0f;   ///< 8-bit intensity levels, on the Euclidean RGB distance
};
/// Tomasi & Manduchi (1998) bilateral filter with a Gaussian range kernel on the RGB distance.
ColourImage bilateralFilterColour(const ColourImage& colour, const ColourBilateralOptions& options);

// ---- Guided image filter (He, Sun, Tang, ECCV 2010, Algorithm 1) --------------------------------------
//
// q_i = mean_a(i) * I_i + mean_b(i) with, per window w_k of radius r,
//   a_k = cov_k(I, p) / (var_k(I) + eps),  b_k = mean_k(p) - a_k mean_k(I).
// All window means are O(1)-per-pixel box filters (running sums in double, the streaming form of an
// integral image; a band of rows at a time, so no image-sized double buffers). Windows are clipped
// at the border; for depth, window statistics are taken over the valid pixels only and a_k, b_k are
// averaged over the windows that hold a valid pixel, so holes never pull values towards 0. eps has the
// units of the guide squared: with the depth as its own guide, a depth variance well above eps (an edge)
// keeps a ~ 1 (no smoothing), one well below it (sensor noise on a surface) gives a ~ 0 (a box mean).

struct DepthGuidedOptions {
  int radius = 2;
  std::string guide = "self";  ///< "self" (the depth image) or "grey" (the registered colour's luma)
  float eps_self = 1e-4f;      ///< m^2 for guide "self": (1 cm)^2, above Kinect noise at 1-2 m
  float eps_grey = 4e-4f;      ///< grey^2 (grey in [0, 1]) for guide "grey": (0.02)^2, grey steps of ~0.1 kept
};
/// guide: nullptr for the depth itself, else a grey image of the same size in [0, 1].
DepthImage guidedFilterDepth(const DepthImage& depth, const GreyImage* guide, int radius, float eps);

struct ColourGuidedOptions {
  int radius = 2;
  std::string guide = "self";  ///< "self" (each channel guides itself) or "grey" (luma guides all three)
  float eps = 0.04f * 0.04f;   ///< intensity^2 with intensities in [0, 1]
};
ColourImage guidedFilterColour(const ColourImage& colour, const ColourGuidedOptions& options);

/// The guided filter on one float plane. valid: nullptr = every pixel, else only pixels with
/// validDepth(valid[i]) are read and written (the others come out 0).
GreyImage guidedFilter(const GreyImage& input, const GreyImage& guide, const GreyImage* valid, int radius,
                       float eps);

// ---- Per-channel selection ------------------------------------------------------------------------------

/// Which filter runs on each channel, by name, plus every filter's parameters. A name is one of
/// "none", "median", "bilateral", "guided", or a '+'-joined chain applied left to right ("median+guided":
/// Sect. 5.1's geometric median followed by the guided filter). Defaults: Sect. 5.1's geometric median and
/// photometric guided filter.
struct EdgePreservingOptions {
  std::string depth = "median";
  std::string colour = "guided";
  int median_size = 3;  ///< 3 or 5 (any odd 3..11); 5x5 removes more noise at ~3x the cost
  BilateralOptions depth_bilateral;
  ColourBilateralOptions colour_bilateral;
  DepthGuidedOptions depth_guided;
  ColourGuidedOptions colour_guided;
};

/// Throws Error naming the option and the accepted values for an unknown filter name or a parameter out
/// of range.
void validate(const EdgePreservingOptions& options);

/// Filters the frame in place: colour first, then depth, so a "grey"-guided depth filter is guided by the
/// denoised colour. Throws Error when the depth filter needs a colour image that is missing or of another
/// size than the depth image.
void applyEdgePreservingFilters(RgbdFrame& frame, const EdgePreservingOptions& options);

}  // namespace rgbdslam
