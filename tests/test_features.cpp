// Feature registration (seed 003 Sect. III-C): Horn's closed form against Eigen's Umeyama, MSAC with
// outliers, and the features / features+icp trackers on rendered synthetic views with known motion.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "rgbdslam/core/error.h"
#include "rgbdslam/odometry/feature_tracker.h"
#include "rgbdslam/odometry/features.h"
#include "rgbdslam/odometry/tracker.h"
#include "rgbdslam/synth/generator.h"
#include "rgbdslam/io/trajectory.h"
#include "test_util.h"

using namespace rgbdslam;

namespace {

Eigen::Isometry3d pose(const Vector6d& xi) { return se3::exp(xi); }

double rotErrDeg(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return so3::angle((a.inverse() * b).linear()) * 180.0 / M_PI;
}
double transErr(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.inverse() * b).translation().norm();
}

std::vector<Eigen::Vector3d> randomPoints(int n, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::Vector3d> p;
  for (int i = 0; i < n; ++i) p.emplace_back(u(rng), u(rng), 2.0 + u(rng));
  return p;
}

}  // namespace

TEST(Horn, MatchesUmeyamaAndRecoversExactMotion) {
  std::mt19937_64 rng(7);
  Vector6d xi;
  xi << 0.3, -0.2, 0.1, 0.4, -0.3, 0.8;  // ~53 deg
  const Eigen::Isometry3d T = pose(xi);
  const auto src = randomPoints(50, rng);
  std::vector<Eigen::Vector3d> dst;
  for (const auto& p : src) dst.push_back(T * p);
  Eigen::Isometry3d est;
  ASSERT_TRUE(hornAlign(src, dst, est));
  EXPECT_LT(transErr(T, est), 1e-10);
  EXPECT_LT(rotErrDeg(T, est), 1e-8);

  // With noise: the same least-squares optimum as Eigen's SVD-based Umeyama (the brute-force twin).
  std::normal_distribution<double> noise(0.0, 0.01);
  for (auto& q : dst) q += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  Eigen::Matrix3Xd A(3, src.size()), B(3, src.size());
  for (std::size_t i = 0; i < src.size(); ++i) {
    A.col(i) = src[i];
    B.col(i) = dst[i];
  }
  Eigen::Isometry3d umeyama(Eigen::umeyama(A, B, false));
  ASSERT_TRUE(hornAlign(src, dst, est));
  EXPECT_LT(transErr(umeyama, est), 1e-9);
  EXPECT_LT(rotErrDeg(umeyama, est), 1e-7);

  // Weights: a weight of 0 removes a grossly wrong pair exactly.
  std::vector<Eigen::Vector3d> src_w = src, dst_w;
  for (const auto& p : src) dst_w.push_back(T * p);
  dst_w[3] += Eigen::Vector3d(5, 5, 5);
  std::vector<double> w(src.size(), 1.0);
  w[3] = 0.0;
  ASSERT_TRUE(hornAlign(src_w, dst_w, est, w));
  EXPECT_LT(transErr(T, est), 1e-10);
}

TEST(Horn, RejectsCollinearAndTooFewPoints) {
  Eigen::Isometry3d est = Eigen::Isometry3d::Identity();
  EXPECT_FALSE(hornAlign({{0, 0, 1}, {0, 0, 2}}, {{0, 0, 1}, {0, 0, 2}}, est));
  EXPECT_FALSE(hornAlign({{0, 0, 1}, {0, 0, 2}, {0, 0, 3}}, {{0, 0, 1}, {0, 0, 2}, {0, 0, 3}}, est));
  EXPECT_FALSE(hornAlign({{0, 0, 1}, {0, 1, 2}, {1, 0, 3}}, {{0, 0, 1}}, est));
}

TEST(Ransac, RecoversMotionWithFortyPercentOutliers) {
  std::mt19937_64 rng(11);
  Vector6d xi;
  xi << 0.15, 0.05, -0.2, -0.1, 0.25, 0.05;
  const Eigen::Isometry3d T = pose(xi);
  const int n = 300;
  const auto src = randomPoints(n, rng);
  std::normal_distribution<double> noise(0.0, 0.003);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::Vector3d> dst;
  std::vector<bool> outlier(n);
  for (int i = 0; i < n; ++i) {
    outlier[i] = i % 5 < 2;  // 40 %
    dst.push_back(outlier[i] ? Eigen::Vector3d(u(rng), u(rng), 2.0 + u(rng))
                             : Eigen::Vector3d(T * src[i] + Eigen::Vector3d(noise(rng), noise(rng), noise(rng))));
  }
  FeatureOptions o;
  o.inlier_threshold = 0.015;
  const RansacResult r = ransacRigid(src, dst, o);
  ASSERT_TRUE(r.valid) << r.failure;
  EXPECT_LT(transErr(T, r.T_dst_src), 0.003);
  EXPECT_LT(rotErrDeg(T, r.T_dst_src), 0.2);
  int true_inliers = 0, false_inliers = 0;
  for (int i : r.inliers) (outlier[i] ? false_inliers : true_inliers)++;
  EXPECT_GE(true_inliers, int(0.95 * 0.6 * n));
  EXPECT_LE(false_inliers, 3);  // a random outlier lands within 1.5 cm of its target only by chance
  EXPECT_LT(r.iterations, o.ransac_iterations);  // the adaptive stop fired
  std::printf("MSAC: %d hypotheses, %d true + %d false inliers, error %.4f m %.3f deg\n", r.iterations,
              true_inliers, false_inliers, transErr(T, r.T_dst_src), rotErrDeg(T, r.T_dst_src));

  // All outliers: no valid model.
  std::vector<Eigen::Vector3d> junk;
  for (int i = 0; i < n; ++i) junk.emplace_back(u(rng), u(rng), 2.0 + u(rng));
  EXPECT_FALSE(ransacRigid(src, junk, o).valid);
  EXPECT_FALSE(ransacRigid({}, {}, o).valid);
}

TEST(FeatureOptions, ValidationNamesTheOption) {
  FeatureOptions o;
  o.detector = "surf";
  try {
    validate(o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("surf"), std::string::npos);
  }
}

namespace {

struct ViewPair {
  RgbdFrame a, b;
  Eigen::Isometry3d T_a_b;  ///< ground-truth motion (b's camera in a's frame)
};

/// Two noiseless views of the textured room: frame 0 of the handheld trajectory and a view moved by `motion`.
ViewPair viewPair(const Eigen::Isometry3d& motion) {
  synth::SynthOptions so;
  so.frames = 1;
  const synth::Generator gen(so);
  const Eigen::Isometry3d T_world_a = gen.groundTruth()[0].T_world_cam;
  ViewPair p;
  p.a = gen.renderAt(T_world_a);
  p.b = gen.renderAt(T_world_a * motion);
  p.a.timestamp = 1.0;
  p.b.timestamp = 1.0 + 1.0 / 30;
  p.T_a_b = motion;
  return p;
}

Eigen::Isometry3d trackPair(const std::string& name, const ViewPair& p, bool* tracked = nullptr) {
  TrackerConfig c;
  c.name = name;
  auto tracker = makeTracker(c, synth::Generator(synth::SynthOptions{}).sensor().camera);
  tracker->track(p.a);
  const TrackingResult r = tracker->track(p.b);
  EXPECT_TRUE(r.T_world_cam.matrix().allFinite());
  if (tracked) *tracked = r.tracked;
  return r.T_world_cam;
}

}  // namespace

TEST(FeatureRegistration, RecoversSmallAndLargeSyntheticMotion) {
  const PinholeCamera camera = synth::Generator(synth::SynthOptions{}).sensor().camera;
  Vector6d small, large;
  small << 0.03, -0.01, 0.02, 0.01, 0.03, -0.01;  // ~2 deg, 4 cm
  large << 0.25, 0.05, -0.15, 0.05, 0.35, 0.1;     // ~21 deg, 30 cm: beyond ICP's basin from the identity
  for (const Vector6d& xi : {small, large}) {
    const ViewPair p = viewPair(se3::exp(xi));
    for (const char* detector : {"orb", "sift"}) {
      FeatureOptions o;
      o.detector = detector;
      const FeatureFrame fa = extractFeatures(p.a, camera, o), fb = extractFeatures(p.b, camera, o);
      ASSERT_GT(fa.size(), 100u) << detector;
      const FeatureRegistration r = registerFeatures(fb, fa, o);
      ASSERT_TRUE(r.valid) << detector << ": " << r.failure;
      std::printf("%s, motion %.1f deg %.3f m: %d matches, %d inliers, error %.4f m %.3f deg\n", detector,
                  so3::angle(p.T_a_b.linear()) * 180 / M_PI, p.T_a_b.translation().norm(), r.matches, r.inliers,
                  transErr(p.T_a_b, r.T_ref_cur), rotErrDeg(p.T_a_b, r.T_ref_cur));
      // Keypoint depth is the exact render at the rounded pixel: the sub-pixel offset bounds the accuracy.
      EXPECT_LT(transErr(p.T_a_b, r.T_ref_cur), 0.02) << detector;
      EXPECT_LT(rotErrDeg(p.T_a_b, r.T_ref_cur), 1.0) << detector;
    }
  }
}

TEST(FeatureTrackers, FeaturesPlusIcpTracksALargeMotionWhereIcpAloneFails) {
  Vector6d large;
  large << 0.25, 0.05, -0.15, 0.05, 0.35, 0.1;
  const ViewPair p = viewPair(se3::exp(large));
  bool icp_tracked = false, fi_tracked = false;
  const Eigen::Isometry3d icp = trackPair("icp-p2l-projective", p, &icp_tracked);
  const Eigen::Isometry3d fi = trackPair("features+icp", p, &fi_tracked);
  const Eigen::Isometry3d f = trackPair("features", p);
  std::printf("large motion: ICP alone %.4f m %.3f deg (tracked %d); features %.4f m %.3f deg; "
              "features+icp %.5f m %.4f deg\n",
              transErr(p.T_a_b, icp), rotErrDeg(p.T_a_b, icp), icp_tracked, transErr(p.T_a_b, f),
              rotErrDeg(p.T_a_b, f), transErr(p.T_a_b, fi), rotErrDeg(p.T_a_b, fi));
  EXPECT_TRUE(fi_tracked);
  EXPECT_LT(transErr(p.T_a_b, fi), 0.005);
  EXPECT_LT(rotErrDeg(p.T_a_b, fi), 0.3);
  // ICP from the identity ends in a wrong minimum (or gives up).
  EXPECT_TRUE(!icp_tracked || transErr(p.T_a_b, icp) > 0.05);
}

TEST(FeatureTrackers, SmallMotionIsAsAccurateAsIcp) {
  Vector6d small;
  small << 0.03, -0.01, 0.02, 0.01, 0.03, -0.01;
  const ViewPair p = viewPair(se3::exp(small));
  const Eigen::Isometry3d fi = trackPair("features+icp", p);
  EXPECT_LT(transErr(p.T_a_b, fi), 0.002);
  EXPECT_LT(rotErrDeg(p.T_a_b, fi), 0.1);
}

TEST(FeatureTrackers, BlankFrameFailsWithoutCrashing) {
  Vector6d small;
  small << 0.03, -0.01, 0.02, 0.01, 0.03, -0.01;
  ViewPair p = viewPair(se3::exp(small));
  p.b.depth.fill(0.0f);
  bool tracked = true;
  const Eigen::Isometry3d T = trackPair("features+icp", p, &tracked);
  EXPECT_FALSE(tracked);
  EXPECT_TRUE(T.matrix().allFinite());
  p.b.colour = ColourImage();  // no colour at all
  EXPECT_TRUE(trackPair("features", p, &tracked).matrix().allFinite());
  EXPECT_FALSE(tracked);
}

TEST(FeatureRegistration, RawColourWithDistortedCameraMatchesUndistortedColour) {
  // The recovering tracker leaves colour raw when the wrapped tracker ignores it; keypoints are then
  // undistorted one by one. Both routes must agree with the ground truth on a real fr1 pair (distorted camera).
  RGBDSLAM_REQUIRE_DATA(folder, "tum_fr1_xyz_pair");
  const TumDataset dataset(folder);
  const PinholeCamera& camera = dataset.sensor().camera;
  ASSERT_FALSE(camera.distortion.isZero());
  const UndistortMap map = makeUndistortMap(camera);
  RgbdFrame raw[2], ideal[2];
  for (int i = 0; i < 2; ++i) {
    raw[i] = dataset.load(i);
    raw[i].depth = undistortDepth(raw[i].depth, map);
    ideal[i] = raw[i];
    ideal[i].colour = undistortColour(raw[i].colour, map);
  }
  ASSERT_TRUE(dataset.groundTruth());
  Eigen::Isometry3d T0, T1;
  ASSERT_TRUE(interpolatePose(*dataset.groundTruth(), raw[0].timestamp, T0));
  ASSERT_TRUE(interpolatePose(*dataset.groundTruth(), raw[1].timestamp, T1));
  const Eigen::Isometry3d truth = T0.inverse() * T1;
  const FeatureOptions o;
  const FeatureRegistration from_raw =
      registerFeatures(extractFeatures(raw[1], camera, o), extractFeatures(raw[0], camera, o), o);
  const FeatureRegistration from_ideal = registerFeatures(extractFeatures(ideal[1], camera.ideal(), o),
                                                          extractFeatures(ideal[0], camera.ideal(), o), o);
  ASSERT_TRUE(from_raw.valid) << from_raw.failure;
  ASSERT_TRUE(from_ideal.valid) << from_ideal.failure;
  std::printf("fr1 pair (motion %.3f m %.2f deg): raw colour %.4f m %.3f deg, undistorted colour %.4f m %.3f deg\n",
              truth.translation().norm(), so3::angle(truth.linear()) * 180 / M_PI, transErr(truth, from_raw.T_ref_cur),
              rotErrDeg(truth, from_raw.T_ref_cur), transErr(truth, from_ideal.T_ref_cur),
              rotErrDeg(truth, from_ideal.T_ref_cur));
  EXPECT_LT(transErr(truth, from_raw.T_ref_cur), 0.02);
  EXPECT_LT(rotErrDeg(truth, from_raw.T_ref_cur), 1.0);
  EXPECT_LT(transErr(truth, from_ideal.T_ref_cur), 0.02);
  EXPECT_LT(rotErrDeg(truth, from_ideal.T_ref_cur), 1.0);
}

namespace {

void expectSameMatches(const std::vector<FeatureMatch>& fast, const std::vector<FeatureMatch>& reference,
                       const std::string& what) {
  ASSERT_EQ(fast.size(), reference.size()) << what;
  for (std::size_t k = 0; k < fast.size(); ++k) {
    EXPECT_EQ(fast[k].current, reference[k].current) << what << ", match " << k;
    EXPECT_EQ(fast[k].reference, reference[k].reference) << what << ", match " << k;
  }
}

FeatureFrame binaryFeatures(int n, int bytes, int alphabet, std::mt19937_64& rng) {
  FeatureFrame f;
  f.points.assign(n, Eigen::Vector3d::Zero());
  f.descriptors = cv::Mat(n, bytes, CV_8U);
  std::uniform_int_distribution<int> pick(0, alphabet - 1);
  for (int i = 0; i < n; ++i)
    for (int b = 0; b < bytes; ++b) f.descriptors.at<std::uint8_t>(i, b) = std::uint8_t(pick(rng) * (255 / (alphabet - 1)));
  return f;
}

}  // namespace

TEST(FeatureMatching, HammingMatrixGivesOpenCVsMatchesBitForBit) {
  // The fast binary matcher against its twin (OpenCV's BFMatcher): random descriptors from a small alphabet, so
  // that equal distances (ties in the nearest, the second and the cross check) are common; ORB's 32 bytes and a
  // width that is not a whole number of 64-bit words; ratio test on and off, cross check on and off.
  std::mt19937_64 rng(7);
  for (const int bytes : {32, 13}) {
    for (const int alphabet : {2, 3, 256}) {
      const FeatureFrame current = binaryFeatures(300, bytes, alphabet, rng);
      const FeatureFrame reference = binaryFeatures(211, bytes, alphabet, rng);
      for (const double ratio : {0.8, 1.0}) {
        for (const bool cross : {true, false}) {
          FeatureOptions o;
          o.ratio = ratio;
          o.cross_check = cross;
          const std::vector<FeatureMatch> reference_matches = matchFeaturesBruteForce(current, reference, o);
          if (alphabet == 256 && ratio == 1.0) {
            EXPECT_GT(reference_matches.size(), 50u);
          }
          expectSameMatches(matchFeatures(current, reference, o), reference_matches,
                            fmt::format("{} bytes, alphabet {}, ratio {}, cross check {}", bytes, alphabet, ratio, cross));
        }
      }
    }
  }
}

TEST(FeatureMatching, RealOrbFeaturesMatchLikeOpenCV) {
  RGBDSLAM_REQUIRE_DATA(folder, "tum_fr1_rpy_100");
  const TumDataset dataset(folder);
  const PinholeCamera& camera = dataset.sensor().camera;
  FeatureOptions o;
  o.max_features = 2000;
  const FeatureFrame first = extractFeatures(dataset.load(0), camera, o);
  for (const int other : {1, 10}) {
    const FeatureFrame current = extractFeatures(dataset.load(other), camera, o);
    ASSERT_GT(current.size(), 500u);
    const std::vector<FeatureMatch> reference_matches = matchFeaturesBruteForce(current, first, o);
    EXPECT_GT(reference_matches.size(), 50u);
    expectSameMatches(matchFeatures(current, first, o), reference_matches, fmt::format("frames {} / 0", other));
  }
}
