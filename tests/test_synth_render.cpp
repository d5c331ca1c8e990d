// The synthetic generator: API contract, determinism, exact ground truth, depth validity, trajectories.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"
#include "rgbdslam/synth/generator.h"

namespace rgbdslam::synth {
namespace {

SynthOptions options(const std::string& scene, const std::string& trajectory, int frames, std::uint64_t seed = 0,
                     const std::string& noise = "none") {
  SynthOptions o;
  o.scene = scene;
  o.trajectory = trajectory;
  o.frames = frames;
  o.seed = seed;
  o.noise = noise;
  return o;
}

bool sameBits(const RgbdFrame& a, const RgbdFrame& b) {
  return a.depth.size() == b.depth.size() && a.colour.size() == b.colour.size() &&
         std::memcmp(a.depth.data(), b.depth.data(), a.depth.size() * sizeof(float)) == 0 &&
         std::memcmp(a.colour.data(), b.colour.data(), a.colour.size() * sizeof(Rgb8)) == 0;
}

double fractionDifferent(const ColourImage& a, const ColourImage& b) {
  std::size_t n = 0;
  for (std::size_t i = 0; i < a.size(); ++i) n += !(a[i] == b[i]);
  return static_cast<double>(n) / static_cast<double>(a.size());
}

TEST(SynthGenerator, SensorMatchesTheContract) {
  const Generator g(options("room", "handheld", 3));
  const SensorConfig& s = g.sensor();
  EXPECT_EQ(s.camera.width, 640);
  EXPECT_EQ(s.camera.height, 480);
  EXPECT_EQ(s.camera.fx, 525.0);
  EXPECT_EQ(s.camera.fy, 525.0);
  EXPECT_EQ(s.camera.cx, 319.5);
  EXPECT_EQ(s.camera.cy, 239.5);
  EXPECT_TRUE(s.camera.distortion.isZero());
  EXPECT_EQ(s.depth.scale, 5000.0);
  EXPECT_EQ(s.depth.invalid, std::vector<std::uint16_t>{0});
  EXPECT_TRUE(s.colour_registered);

  const RgbdFrame f = g.render(2);
  EXPECT_EQ(f.index, 2);
  EXPECT_EQ(f.depth.width(), 640);
  EXPECT_EQ(f.depth.height(), 480);
  EXPECT_EQ(f.colour.width(), 640);
  EXPECT_EQ(f.colour.height(), 480);
  EXPECT_DOUBLE_EQ(f.timestamp, g.groundTruth()[2].timestamp);
}

TEST(SynthGenerator, TimestampsAreFirstStampPlusKOverFps) {
  SynthOptions o = options("poster", "handheld", 50);
  o.fps = 25.0;
  const Generator g(o);
  ASSERT_EQ(g.groundTruth().size(), 50u);
  for (int k = 0; k < 50; ++k) EXPECT_NEAR(g.groundTruth()[k].timestamp, kFirstStamp + k / 25.0, 1e-9);
}

TEST(SynthGenerator, RejectsBadOptionsWithClearErrors) {
  auto message = [](const SynthOptions& o) {
    try {
      Generator g(o);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message(options("kitchen", "handheld", 10)).find("kitchen"), std::string::npos);
  EXPECT_NE(message(options("room", "jump", 10)).find("jump"), std::string::npos);
  EXPECT_NE(message(options("room", "loop", 10, 0, "gauss")).find("gauss"), std::string::npos);
  EXPECT_NE(message(options("room", "loop", 0)).find("frames"), std::string::npos);
  SynthOptions bad_fps = options("room", "loop", 10);
  bad_fps.fps = 0;
  EXPECT_NE(message(bad_fps).find("fps"), std::string::npos);
  const Generator g(options("room", "loop", 4));
  EXPECT_THROW(g.render(4), Error);
  EXPECT_THROW(g.render(-1), Error);
}

TEST(SynthGenerator, ListsItsNames) {
  EXPECT_EQ(sceneNames(), (std::vector<std::string>{"room", "poster", "corridor", "room-mover"}));
  EXPECT_EQ(trajectoryNames(), (std::vector<std::string>{"handheld", "fast-rotation", "loop"}));
  EXPECT_EQ(noiseNames(), (std::vector<std::string>{"none", "kinect"}));
  for (const auto& s : sceneNames()) EXPECT_FALSE(describeScene(s).empty());
  for (const auto& t : trajectoryNames()) EXPECT_FALSE(describeTrajectory(t).empty());
  EXPECT_THROW(describeScene("nowhere"), Error);
}

TEST(SynthDeterminism, SameOptionsGiveBitIdenticalFrames) {
  for (const std::string noise : {"none", "kinect"}) {
    const Generator a(options("room", "handheld", 20, 7, noise)), b(options("room", "handheld", 20, 7, noise));
    for (const int k : {0, 13}) EXPECT_TRUE(sameBits(a.render(k), b.render(k))) << noise << " frame " << k;
    for (std::size_t k = 0; k < a.groundTruth().size(); ++k)
      EXPECT_TRUE(a.groundTruth()[k].T_world_cam.matrix() == b.groundTruth()[k].T_world_cam.matrix());
  }
}

TEST(SynthDeterminism, IndependentOfThreadCount) {
  const Generator g(options("room", "fast-rotation", 10, 3, "kinect"));
  const RgbdFrame parallel = g.render(5);
  RgbdFrame serial;
  {
    tbb::global_control one_thread(tbb::global_control::max_allowed_parallelism, 1);
    const Generator g1(options("room", "fast-rotation", 10, 3, "kinect"));
    serial = g1.render(5);
  }
  EXPECT_TRUE(sameBits(parallel, serial));
}

TEST(SynthDeterminism, DifferentSeedsDiffer) {
  const Generator a(options("room", "handheld", 10, 1)), b(options("room", "handheld", 10, 2));
  EXPECT_GT(fractionDifferent(a.render(0).colour, b.render(0).colour), 0.5);
  EXPECT_FALSE(a.groundTruth()[5].T_world_cam.isApprox(b.groundTruth()[5].T_world_cam, 1e-6));
  // The noise changes the frame; the noiseless render of a noisy generator equals a noiseless generator's.
  const Generator noisy(options("poster", "handheld", 10, 1, "kinect")), clean(options("poster", "handheld", 10, 1));
  EXPECT_FALSE(sameBits(noisy.render(3), noisy.renderNoiseless(3)));
  EXPECT_TRUE(sameBits(noisy.renderNoiseless(3), clean.render(3)));
}

TEST(SynthDeterminism, RenderAtMatchesRenderNoiseless) {
  const Generator g(options("corridor", "loop", 12, 4, "kinect"));
  EXPECT_TRUE(sameBits(g.renderAt(g.groundTruth()[6].T_world_cam), g.renderNoiseless(6)));
}

/// Fraction of valid pixels of frame k whose depth, moved into frame l by the ground-truth motion, agrees with
/// frame l's depth within tolerance. Frame l is sampled by bilinear interpolation of inverse depth, which is
/// exact on planes (1/z is affine in u, v there); pixels that land on depth edges or are occluded in l are
/// left out.
struct Consistency {
  std::size_t considered = 0, agree = 0, valid = 0;
  double median_error = 0;
};

Consistency groundTruthConsistency(const Generator& g, int k, int l, double tolerance) {
  const RgbdFrame a = g.renderNoiseless(k), b = g.renderNoiseless(l);
  const PinholeCamera& cam = g.sensor().camera;
  const Eigen::Isometry3d T_l_k = g.groundTruth()[l].T_world_cam.inverse() * g.groundTruth()[k].T_world_cam;
  Consistency c;
  std::vector<double> errors;
  for (int v = 0; v < cam.height; ++v)
    for (int u = 0; u < cam.width; ++u) {
      const float z = a.depth(u, v);
      if (!validDepth(z)) continue;
      ++c.valid;
      const Eigen::Vector3d p = T_l_k * cam.backproject(u, v, z);
      if (p.z() <= 0) continue;
      const Eigen::Vector2d uv = cam.project(p);
      const int u0 = static_cast<int>(std::floor(uv.x())), v0 = static_cast<int>(std::floor(uv.y()));
      if (u0 < 0 || v0 < 0 || u0 + 1 >= cam.width || v0 + 1 >= cam.height) continue;
      const float d[4] = {b.depth(u0, v0), b.depth(u0 + 1, v0), b.depth(u0, v0 + 1), b.depth(u0 + 1, v0 + 1)};
      const float lo = *std::min_element(d, d + 4), hi = *std::max_element(d, d + 4);
      if (!validDepth(lo) || hi > lo * 1.02f) continue;  // a depth edge in frame l
      const double tx = uv.x() - u0, ty = uv.y() - v0;
      const double inverse = (1 - tx) * (1 - ty) / d[0] + tx * (1 - ty) / d[1] + (1 - tx) * ty / d[2] + tx * ty / d[3];
      const double observed = 1.0 / inverse;
      if (observed < p.z() - 0.01) continue;  // occluded in frame l
      ++c.considered;
      const double error = std::abs(observed - p.z());
      errors.push_back(error);
      c.agree += error < tolerance;
    }
  if (!errors.empty()) {
    std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
    c.median_error = errors[errors.size() / 2];
  }
  return c;
}

class SynthCombination : public ::testing::TestWithParam<std::tuple<std::string, std::string>> {};

TEST_P(SynthCombination, GroundTruthMotionExplainsTheNextFrame) {
  const auto& [scene, trajectory] = GetParam();
  const Generator g(options(scene, trajectory, 40, 11));
  for (const auto& [k, l] : std::vector<std::pair<int, int>>{{0, 1}, {20, 21}, {30, 33}}) {
    const Consistency c = groundTruthConsistency(g, k, l, 0.001);
    ASSERT_GT(c.considered, c.valid / 2) << scene << "/" << trajectory << " " << k << "->" << l;
    EXPECT_GT(static_cast<double>(c.agree) / c.considered, 0.95) << scene << "/" << trajectory << " " << k << "->" << l;
    EXPECT_LT(c.median_error, 1e-4) << scene << "/" << trajectory << " " << k << "->" << l;
  }
}

TEST_P(SynthCombination, DepthIsValidOverMostOfTheImage) {
  const auto& [scene, trajectory] = GetParam();
  const Generator noiseless(options(scene, trajectory, 60, 5)), kinect(options(scene, trajectory, 60, 5, "kinect"));
  // The corridor's far end is deliberately beyond the Kinect's 5 m, so less of it is measured.
  const double min_kinect_fraction = scene == "corridor" ? 0.6 : 0.9;
  for (int k = 0; k < 60; k += 15) {
    const RgbdFrame exact = noiseless.render(k), noisy = kinect.render(k);
    std::size_t hit = 0, in_range = 0, measured = 0;
    float nearest = 1e9f;
    for (std::size_t i = 0; i < exact.depth.size(); ++i) {
      const float z = exact.depth[i];
      if (validDepth(z)) {
        ++hit;
        nearest = std::min(nearest, z);
        in_range += z >= 0.4f && z <= 5.0f;
      }
      measured += validDepth(noisy.depth[i]);
    }
    const double n = static_cast<double>(exact.depth.size());
    EXPECT_GT(hit / n, 0.99) << scene << "/" << trajectory << " frame " << k;
    EXPECT_GE(nearest, 0.4f) << scene << "/" << trajectory << " frame " << k;  // never inside the near limit
    EXPECT_GT(in_range / n, min_kinect_fraction) << scene << "/" << trajectory << " frame " << k;
    EXPECT_GT(measured / n, min_kinect_fraction) << scene << "/" << trajectory << " frame " << k;
  }
}

TEST_P(SynthCombination, PosesAreRigidAndTheCameraMovesAsDescribed) {
  const auto& [scene, trajectory] = GetParam();
  const int frames = 90;
  const Generator g(options(scene, trajectory, frames, 9));
  const Trajectory& gt = g.groundTruth();
  double max_rate = 0, max_speed = 0, max_offset = 0;
  for (int k = 0; k + 1 < frames; ++k) {
    ASSERT_TRUE(se3::isValid(gt[k].T_world_cam, 1e-9));
    const Eigen::Isometry3d step = gt[k].T_world_cam.inverse() * gt[k + 1].T_world_cam;
    const double dt = gt[k + 1].timestamp - gt[k].timestamp;
    max_rate = std::max(max_rate, so3::angle(step.linear()) / dt);
    max_speed = std::max(max_speed, step.translation().norm() / dt);
    max_offset = std::max(max_offset, (gt[k].T_world_cam.translation() - gt[0].T_world_cam.translation()).norm());
  }
  if (trajectory == "fast-rotation") {
    EXPECT_GT(max_rate, 1.0);
    EXPECT_LT(max_rate, 3.0);
    EXPECT_LT(max_offset, 0.04);
  } else {
    EXPECT_LT(max_rate, 0.7);
    EXPECT_LT(max_speed, 0.5);
    EXPECT_GT(max_speed, 0.01);  // it does move
  }
}

INSTANTIATE_TEST_SUITE_P(AllScenesAndTrajectories, SynthCombination,
                         ::testing::Combine(::testing::Values("room", "poster", "corridor"),
                                            ::testing::Values("handheld", "fast-rotation", "loop")),
                         [](const auto& test_info) {
                           std::string name = std::get<0>(test_info.param) + "_" + std::get<1>(test_info.param);
                           std::replace(name.begin(), name.end(), '-', '_');
                           return name;
                         });

TEST(SynthLoop, LastPoseEqualsTheFirst) {
  for (const auto& scene : sceneNames())
    for (const int frames : {2, 60, 450}) {  // 450 frames (15 s) is long enough for the room's full turn
      const Generator g(options(scene, "loop", frames, 21));
      const Trajectory& gt = g.groundTruth();
      EXPECT_TRUE(gt.back().T_world_cam.isApprox(gt.front().T_world_cam, 1e-12)) << scene << " " << frames;
      double farthest = 0;
      for (const auto& p : gt)
        farthest = std::max(farthest, (p.T_world_cam.translation() - gt.front().T_world_cam.translation()).norm());
      if (frames >= 60) {
        EXPECT_GT(farthest, 0.05) << scene << " " << frames << ": the loop should go somewhere";
      }
    }
}

TEST(SynthLoop, LongRoomLoopTurnsAllTheWayRoundAndStaysInRange) {
  const Generator g(options("room", "loop", 450, 2));
  double total_turn = 0;
  const Trajectory& gt = g.groundTruth();
  for (std::size_t k = 0; k + 1 < gt.size(); ++k)
    total_turn += so3::angle((gt[k].T_world_cam.inverse() * gt[k + 1].T_world_cam).linear());
  EXPECT_GT(total_turn, 6.0);
  for (int k = 0; k < 450; k += 75) {
    const RgbdFrame f = g.renderNoiseless(k);
    float nearest = 1e9f, farthest = 0;
    for (std::size_t i = 0; i < f.depth.size(); ++i) {
      ASSERT_TRUE(validDepth(f.depth[i]));
      nearest = std::min(nearest, f.depth[i]);
      farthest = std::max(farthest, f.depth[i]);
    }
    EXPECT_GE(nearest, 0.4f) << "frame " << k;
    EXPECT_LE(farthest, 5.0f) << "frame " << k;
  }
}

TEST(SynthScenes, PosterIsOnePlaneAndTheRoomIsNot) {
  // Fit a plane to the back-projected points: the poster scene is exactly planar, the room far from it.
  auto planeResidual = [](const std::string& scene) {
    const Generator g(options(scene, "handheld", 1));
    const RgbdFrame f = g.renderNoiseless(0);
    std::vector<Eigen::Vector3d> points;
    for (int v = 0; v < 480; v += 4)
      for (int u = 0; u < 640; u += 4)
        if (validDepth(f.depth(u, v))) points.push_back(g.sensor().camera.backproject(u, v, f.depth(u, v)));
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& p : points) mean += p;
    mean /= static_cast<double>(points.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const auto& p : points) cov += (p - mean) * (p - mean).transpose();
    return std::sqrt(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov / static_cast<double>(points.size())).eigenvalues()[0]);
  };
  EXPECT_LT(planeResidual("poster"), 1e-5);
  EXPECT_GT(planeResidual("room"), 0.05);
}

TEST(SynthScenes, PosterIsRichlyTexturedAndTheCorridorIsPlain) {
  auto meanGradient = [](const std::string& scene) {
    const Generator g(options(scene, "handheld", 1));
    const ColourImage c = g.renderNoiseless(0).colour;
    double sum = 0;
    for (int v = 0; v < 480; ++v)
      for (int u = 0; u + 1 < 640; ++u) sum += std::abs(int(c(u + 1, v).g) - int(c(u, v).g));
    return sum / (480.0 * 639.0);
  };
  const double poster = meanGradient("poster"), room = meanGradient("room"), corridor = meanGradient("corridor");
  EXPECT_GT(poster, 3 * corridor);
  EXPECT_GT(room, 2 * corridor);
  EXPECT_LT(corridor, 1.5);
}

}  // namespace
}  // namespace rgbdslam::synth
