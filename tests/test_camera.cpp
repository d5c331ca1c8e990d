// Camera model: projection round trips, distortion inverse, pyramid scaling, presets, undistortion maps.
#include <gtest/gtest.h>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/error.h"

using namespace rgbdslam;

TEST(Camera, ProjectBackprojectRoundTrip) {
  const PinholeCamera cam = sensorPreset("tum_fr1").camera;
  const Eigen::Vector3d p = cam.backproject(100.5, 200.25, 1.7);
  EXPECT_NEAR(p.z(), 1.7, 1e-15);
  const Eigen::Vector2d uv = cam.project(p);
  EXPECT_NEAR(uv.x(), 100.5, 1e-12);
  EXPECT_NEAR(uv.y(), 200.25, 1e-12);
}

TEST(Camera, UndistortInvertsDistort) {
  const PinholeCamera cam = sensorPreset("tum_fr1").camera;
  for (double u : {5.0, 100.0, 320.0, 600.0})
    for (double v : {5.0, 240.0, 470.0}) {
      const Eigen::Vector3d p = cam.backproject(u, v, 1.0);
      const Eigen::Vector2d raw = cam.projectDistorted(p);
      const Eigen::Vector2d ideal = cam.undistortPixel(raw);
      EXPECT_NEAR(ideal.x(), u, 1e-6);
      EXPECT_NEAR(ideal.y(), v, 1e-6);
    }
}

TEST(Camera, DistortionMatchesOpenCvFormula) {
  // Hand-evaluated OpenCV model at x = (0.3, -0.2).
  const Distortion d{0.1, -0.05, 0.001, 0.002, 0.01};
  const double x = 0.3, y = -0.2, r2 = x * x + y * y;
  const double radial = 1 + 0.1 * r2 - 0.05 * r2 * r2 + 0.01 * r2 * r2 * r2;
  const Eigen::Vector2d ref(x * radial + 2 * 0.001 * x * y + 0.002 * (r2 + 2 * x * x),
                            y * radial + 0.001 * (r2 + 2 * y * y) + 2 * 0.002 * x * y);
  EXPECT_LT((d.distort({x, y}) - ref).norm(), 1e-15);
}

TEST(Camera, ScaledKeepsPixelCentres) {
  const PinholeCamera cam = sensorPreset("tum_fr2").camera;
  const PinholeCamera half = cam.scaled(0.5);
  EXPECT_EQ(half.width, 320);
  EXPECT_EQ(half.height, 240);
  // A 3-D point projects to (u + 0.5) * 0.5 - 0.5 at half resolution.
  const Eigen::Vector3d p(0.2, -0.1, 2.0);
  const Eigen::Vector2d full = cam.project(p), low = half.project(p);
  EXPECT_NEAR(low.x(), (full.x() + 0.5) * 0.5 - 0.5, 1e-12);
  EXPECT_NEAR(low.y(), (full.y() + 0.5) * 0.5 - 0.5, 1e-12);
}

TEST(Camera, Presets) {
  for (const auto& name : sensorPresetNames()) {
    const SensorConfig s = sensorPreset(name);
    EXPECT_EQ(s.name, name);
    EXPECT_TRUE(s.camera.valid());
  }
  EXPECT_EQ(sensorPreset("7scenes").depth.scale, 1000.0);
  EXPECT_TRUE(sensorPreset("7scenes").depth.isInvalid(65535));
  EXPECT_FALSE(sensorPreset("7scenes").colour_registered);
  EXPECT_THROW(sensorPreset("kinect9"), Error);
}

TEST(Camera, UndistortDepthMovesPixelsTowardIdealPositions) {
  PinholeCamera cam = sensorPreset("tum_fr1").camera;
  // A raw image whose pixel value is its own column index: after undistortion, pixel (u, v) must
  // hold the raw column that the distortion model maps it to.
  DepthImage raw(cam.width, cam.height);
  for (int v = 0; v < cam.height; ++v)
    for (int u = 0; u < cam.width; ++u) raw(u, v) = static_cast<float>(u + 1);
  const UndistortMap map = makeUndistortMap(cam);
  const DepthImage ideal = undistortDepth(raw, map);
  for (int v : {50, 240, 400})
    for (int u : {60, 320, 580}) {
      const Eigen::Vector2d src = cam.projectDistorted(cam.backproject(u, v, 1.0));
      EXPECT_EQ(ideal(u, v), std::round(src.x()) + 1) << u << "," << v;
    }
  // With zero distortion the map is the identity.
  const DepthImage same = undistortDepth(raw, makeUndistortMap(cam.ideal()));
  EXPECT_EQ(same(123, 77), raw(123, 77));
}
