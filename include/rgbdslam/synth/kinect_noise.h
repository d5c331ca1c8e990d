#pragma once
// A Kinect v1 (structured light) noise model for synthetic depth:
//  - axial Gaussian noise sigma_z(z, theta) of Nguyen, Izadi & Lovell, "Modeling Kinect Sensor Noise for
//    Improved 3D Reconstruction and Tracking", 3DIMPVT 2012;
//  - disparity quantisation z = f b / d with d quantised to 1/8 pixel (Khoshelham & Elberink 2012), so the
//    depth step grows as z^2 / (8 f b);
//  - dropouts: projector shadows and pixels next to depth discontinuities, grazing incidence, range
//    limits, and a few random speckles;
//  - light Gaussian colour noise.
// Every random draw is a hash of (seed, frame, pixel, stream), so results are deterministic and independent
// of thread scheduling.
#include <cstdint>

#include "rgbdslam/core/image.h"

namespace rgbdslam::synth {

struct KinectNoiseModel {
  double focal_px = 525.0;            ///< IR focal length
  double baseline_m = 0.075;          ///< projector-camera baseline
  double disparity_subpixel = 8.0;    ///< disparity quantised to 1 / this many pixels
  double min_depth = 0.4;             ///< closer than this: no measurement
  double max_depth = 5.0;             ///< farther than this: no measurement
  double grazing_start_deg = 70.0;    ///< dropout probability ramps from 0 here ...
  double grazing_full_deg = 80.0;     ///< ... to 1 here (incidence angle to the surface normal)
  double edge_relative_jump = 0.04;   ///< a neighbour differing by more than this fraction of z marks an edge
  double edge_dropout = 0.8;          ///< probability of losing a pixel next to a depth edge
  double shadow_margin_px = 0.25;     ///< disparity margin before a pixel counts as in the projector's shadow
  double random_dropout = 0.001;      ///< speckle dropouts anywhere
  double colour_sigma = 2.0;          ///< Gaussian colour noise per channel (8-bit units)
};

/// Nguyen et al. 2012 axial noise: 0.0012 + 0.0019 (z - 0.4)^2 [+ 0.0001 / sqrt(z) * theta^2 / (pi/2 - theta)^2
/// for theta > 10 deg]. Metres; theta is the incidence angle in radians.
double kinectAxialSigma(double z, double incidence_rad);
/// Depth after rounding the disparity f b / z to the model's sub-pixel grid.
double kinectQuantiseDepth(double z, const KinectNoiseModel& model = {});
/// Depth step of the quantisation at z (metres): ~ z^2 / (subpixel f b).
double kinectQuantisationStep(double z, const KinectNoiseModel& model = {});

/// Applies the model in place. `exact` is the noiseless depth (metres, 0 = no surface), `cos_incidence` the
/// cosine of the angle between each pixel's ray and the surface normal (same size). `colour` may be empty.
void applyKinectNoise(DepthImage& depth, const Image<float>& cos_incidence, ColourImage& colour,
                      std::uint64_t seed, int frame, const KinectNoiseModel& model = {});

}  // namespace rgbdslam::synth
