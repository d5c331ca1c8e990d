// The "room-mover" scene: a person-sized box walking through the room on a known path.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "rgbdslam/core/error.h"
#include "rgbdslam/synth/generator.h"

namespace rgbdslam::synth {
namespace {

SynthOptions moverOptions(int frames, const std::string& noise = "none", const std::string& scene = "room-mover") {
  SynthOptions o;
  o.scene = scene;
  o.frames = frames;
  o.noise = noise;
  o.seed = 4;
  return o;
}

double labelledFraction(const Image<std::uint8_t>& labels) {
  std::size_t n = 0;
  for (std::size_t i = 0; i < labels.size(); ++i) n += labels[i] != 0;
  return static_cast<double>(n) / static_cast<double>(labels.size());
}

}  // namespace

TEST(SynthMover, IsDeterministicAndHasAGroundTruthPath) {
  const Generator a(moverOptions(20, "kinect")), b(moverOptions(20, "kinect"));
  ASSERT_EQ(a.movingObjects().size(), 1u);
  EXPECT_EQ(a.movingObjects()[0].path.size(), 20u);
  for (const int k : {0, 17}) {
    const RgbdFrame fa = a.render(k), fb = b.render(k);
    EXPECT_EQ(std::memcmp(fa.depth.data(), fb.depth.data(), fa.depth.size() * sizeof(float)), 0) << k;
    EXPECT_EQ(std::memcmp(fa.colour.data(), fb.colour.data(), fa.colour.size() * sizeof(Rgb8)), 0) << k;
    const auto la = a.movingObjectLabels(k), lb = b.movingObjectLabels(k);
    EXPECT_EQ(std::memcmp(la.data(), lb.data(), la.size()), 0) << k;
  }
  // The camera is filmed exactly like the plain room; static scenes have no moving objects.
  const Generator room(moverOptions(20, "none", "room"));
  EXPECT_TRUE(room.movingObjects().empty());
  EXPECT_EQ(labelledFraction(room.movingObjectLabels(3)), 0.0);
  for (std::size_t k = 0; k < 20; ++k)
    EXPECT_TRUE(room.groundTruth()[k].T_world_cam.matrix() == a.groundTruth()[k].T_world_cam.matrix());
  EXPECT_THROW(a.movingObjectLabels(20), Error);
}

TEST(SynthMover, ObjectIsWhereTheGroundTruthSaysAndTheRestIsTheRoom) {
  const Generator mover(moverOptions(90)), room(moverOptions(90, "none", "room"));
  const PinholeCamera& camera = mover.sensor().camera;
  const MovingObject& object = mover.movingObjects()[0];
  double fraction_sum = 0, fraction_min = 1, fraction_max = 0;
  for (const int k : {0, 30, 60, 89}) {
    const RgbdFrame f = mover.renderNoiseless(k), r = room.renderNoiseless(k);
    const Image<std::uint8_t> labels = mover.movingObjectLabels(k);
    const Eigen::Isometry3d& T_world_cam = mover.groundTruth()[static_cast<std::size_t>(k)].T_world_cam;
    const Eigen::Isometry3d T_object_cam = object.path[static_cast<std::size_t>(k)].T_world_cam.inverse() * T_world_cam;
    // The pixel at the projection of the box centre shows the box: its back-projected point lies on the
    // box's surface (inside the half extents, on one face).
    const Eigen::Vector3d centre_cam = T_world_cam.inverse() * object.path[static_cast<std::size_t>(k)].T_world_cam.translation();
    ASSERT_GT(centre_cam.z(), 0.5) << k;
    const Eigen::Vector2d uv = camera.project(centre_cam);
    const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
    ASSERT_TRUE(f.depth.inside(u, v)) << k;
    EXPECT_EQ(labels(u, v), 1) << k;
    const Eigen::Vector3d local = T_object_cam * camera.backproject(u, v, f.depth(u, v));
    const Eigen::Vector3d excess = local.cwiseAbs() - object.half_extents;
    EXPECT_LT(excess.maxCoeff(), 1e-4) << k;   // inside the box ...
    EXPECT_GT(excess.maxCoeff(), -1e-4) << k;  // ... and on its surface
    // Every pixel the box does not cover is exactly the plain room's.
    std::size_t differing = 0;
    for (std::size_t i = 0; i < labels.size(); ++i)
      if (labels[i] == 0) differing += f.depth[i] != r.depth[i] || !(f.colour[i] == r.colour[i]);
    EXPECT_EQ(differing, 0u) << k;
    const double fraction = labelledFraction(labels);
    fraction_sum += fraction, fraction_min = std::min(fraction_min, fraction), fraction_max = std::max(fraction_max, fraction);
  }
  std::printf("room-mover: the box covers %.1f %% of the view on average (%.1f-%.1f %%)\n", 25 * fraction_sum,
              100 * fraction_min, 100 * fraction_max);
  EXPECT_GT(fraction_min, 0.12);
  EXPECT_LT(fraction_max, 0.45);
  // It walks: 0.19-0.69 m/s along its ellipse (0.55 x 0.15 m semi-axes, 5 s a lap), never stopping.
  double slowest = 1e9, fastest = 0;
  for (std::size_t k = 0; k + 1 < object.path.size(); ++k) {
    const double speed = 30 * (object.path[k + 1].T_world_cam.translation() - object.path[k].T_world_cam.translation()).norm();
    slowest = std::min(slowest, speed), fastest = std::max(fastest, speed);
  }
  EXPECT_GT(slowest, 0.15);
  EXPECT_GT(fastest, 0.6);
  EXPECT_LT(fastest, 0.8);
}

}  // namespace rgbdslam::synth
