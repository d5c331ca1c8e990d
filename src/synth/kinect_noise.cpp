#include "rgbdslam/synth/kinect_noise.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "random.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"

namespace rgbdslam::synth {
namespace {

using detail::gaussian;
using detail::hashOf;
using detail::uniform01;

constexpr double kPi = 3.14159265358979323846;

// Independent random streams per pixel.
enum Stream : std::uint64_t { kDepthNoise = 1, kEdge, kGrazing, kSpeckle, kRed, kGreen, kBlue };

}  // namespace

double kinectAxialSigma(double z, double incidence_rad) {
  double sigma = 0.0012 + 0.0019 * (z - 0.4) * (z - 0.4);
  if (incidence_rad > 10.0 * kPi / 180.0) {
    const double theta = std::min(incidence_rad, kPi / 2 - 1e-3);
    sigma += 0.0001 / std::sqrt(z) * theta * theta / ((kPi / 2 - theta) * (kPi / 2 - theta));
  }
  return sigma;
}

double kinectQuantiseDepth(double z, const KinectNoiseModel& model) {
  if (!(z > 0)) return 0.0;
  const double fb = model.focal_px * model.baseline_m;
  const double disparity = std::round(fb / z * model.disparity_subpixel) / model.disparity_subpixel;
  return disparity > 0 ? fb / disparity : 0.0;
}

double kinectQuantisationStep(double z, const KinectNoiseModel& model) {
  return z * z / (model.disparity_subpixel * model.focal_px * model.baseline_m);
}

void applyKinectNoise(DepthImage& depth, const Image<float>& cos_incidence, ColourImage& colour, std::uint64_t seed,
                      int frame, const KinectNoiseModel& model) {
  const int width = depth.width(), height = depth.height();
  if (cos_incidence.width() != width || cos_incidence.height() != height)
    fail("synth: Kinect noise needs an incidence image of the depth's size ({}x{}), got {}x{}", width, height,
         cos_incidence.width(), cos_incidence.height());
  if (!colour.empty() && (colour.width() != width || colour.height() != height))
    fail("synth: Kinect noise needs a colour image of the depth's size ({}x{}), got {}x{}", width, height,
         colour.width(), colour.height());

  const DepthImage exact = depth;
  const std::uint64_t frame_key = hashOf(seed, 0x4B1EC7u, static_cast<std::uint64_t>(frame));
  const double fb = model.focal_px * model.baseline_m;
  const double cos_full = std::cos(model.grazing_full_deg * kPi / 180.0);
  // One hash per pixel; each stream is one more mixing step of it.
  auto draw = [&](std::uint64_t pixel_key, Stream stream) { return detail::mix64(pixel_key + stream * 0x9E3779B97F4A7C15ull); };

  parallelFor(
      0, height,
      [&](int v) {
        const float* z_row = exact.row(v);
        float* out_row = depth.row(v);
        // Projector shadow (projector baseline_m to the camera's right, +x): pixel p is unlit when some q to
        // its right satisfies d_q - d_p >= u_q - u_p, i.e. q lies on the projector's ray to p. One right-to-left
        // pass with the running maximum of d_q - u_q finds all of them.
        double shadow_key = -std::numeric_limits<double>::infinity();
        for (int u = width - 1; u >= 0; --u) {
          const double z = z_row[u];
          if (!(z > 0)) continue;
          const double key = fb / z - u;
          const bool shadowed = shadow_key >= key + model.shadow_margin_px;
          shadow_key = std::max(shadow_key, key);
          if (shadowed) out_row[u] = -1.0f;  // marked; cleared below
        }
        for (int u = 0; u < width; ++u) {
          const double z = z_row[u];
          const std::uint64_t pixel = hashOf(frame_key, static_cast<std::uint64_t>(v) * width + u);
          if (!(z > 0) || out_row[u] < 0.0f || z < model.min_depth || z > model.max_depth) {
            out_row[u] = 0.0f;
            continue;
          }
          const double cos_theta = std::clamp(static_cast<double>(cos_incidence.row(v)[u]), 0.0, 1.0);
          if (cos_theta <= cos_full) {
            out_row[u] = 0.0f;
            continue;
          }
          const double theta = std::acos(cos_theta);
          const double theta_deg = theta * 180.0 / kPi;
          if (theta_deg > model.grazing_start_deg &&
              uniform01(draw(pixel, kGrazing)) <
                  (theta_deg - model.grazing_start_deg) / (model.grazing_full_deg - model.grazing_start_deg)) {
            out_row[u] = 0.0f;
            continue;
          }
          bool edge = false;
          for (int dv = -1; dv <= 1 && !edge; ++dv)
            for (int du = -1; du <= 1; ++du) {
              if (!exact.inside(u + du, v + dv)) continue;
              const double zq = exact(u + du, v + dv);
              if (!(zq > 0) || std::abs(zq - z) > model.edge_relative_jump * z) {
                edge = true;
                break;
              }
            }
          if ((edge && uniform01(draw(pixel, kEdge)) < model.edge_dropout) ||
              uniform01(draw(pixel, kSpeckle)) < model.random_dropout) {
            out_row[u] = 0.0f;
            continue;
          }
          const double noisy = z + kinectAxialSigma(z, theta) * gaussian(draw(pixel, kDepthNoise));
          out_row[u] = static_cast<float>(kinectQuantiseDepth(noisy, model));
        }
        if (!colour.empty() && model.colour_sigma > 0) {
          Rgb8* c_row = colour.row(v);
          // Irwin-Hall: the sum of four 16-bit uniforms, scaled to unit variance, is Gaussian enough for
          // colour noise and far cheaper than Box-Muller.
          auto noisy = [&](std::uint8_t value, std::uint64_t pixel, Stream stream) {
            const std::uint64_t h = draw(pixel, stream);
            const double sum = static_cast<double>((h & 0xFFFF) + ((h >> 16) & 0xFFFF) + ((h >> 32) & 0xFFFF) + (h >> 48));
            const double unit = (sum / 65536.0 - 2.0) * 1.7320508075688772;  // var of 4 U(0,1) = 1/3
            const double x = value + model.colour_sigma * unit;
            return static_cast<std::uint8_t>(std::clamp(x + 0.5, 0.0, 255.0));
          };
          for (int u = 0; u < width; ++u) {
            const std::uint64_t pixel = hashOf(frame_key ^ 0xC0100Full, static_cast<std::uint64_t>(v) * width + u);
            c_row[u] = {noisy(c_row[u].r, pixel, kRed), noisy(c_row[u].g, pixel, kGreen), noisy(c_row[u].b, pixel, kBlue)};
          }
        }
      },
      8);
}

}  // namespace rgbdslam::synth
