// TUM trajectory reading (read_file_list semantics), atomic writing and pose interpolation.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"
#include "rgbdslam/io/trajectory.h"
#include "test_util.h"

namespace rgbdslam {
namespace {

std::string writeText(const std::filesystem::path& dir, const std::string& name, const std::string& text) {
  const std::string path = (dir / name).string();
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

std::string errorOf(const std::string& path) {
  try {
    readTumTrajectory(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(TumTrajectoryRead, FollowsReadFileListRules) {
  const auto dir = test::tempDir();
  // Comments, blank lines, commas, tabs, CRLF, runs of spaces, a one-field line (dropped like
  // read_file_list does), unsorted stamps, a duplicate (the later one wins), extra trailing columns.
  const std::string path = writeText(dir, "traj.txt",
                                     "# timestamp tx ty tz qx qy qz qw\n"
                                     "\n"
                                     "2.0 1 2 3 0 0 0 1\r\n"
                                     "1.0,0.5,0.25,0.125,0,0,0,2\n"
                                     "3.0\t\t4  5   6 0 0 1 0 extra 99\n"
                                     "17\n"
                                     "2.0 7 8 9 0 0 0 1\n"
                                     "   \n");
  const Trajectory t = readTumTrajectory(path);
  ASSERT_EQ(t.size(), 3u);
  EXPECT_EQ(t[0].timestamp, 1.0);
  EXPECT_EQ(t[1].timestamp, 2.0);
  EXPECT_EQ(t[2].timestamp, 3.0);
  EXPECT_EQ(t[0].T_world_cam.translation(), Eigen::Vector3d(0.5, 0.25, 0.125));
  EXPECT_EQ(t[1].T_world_cam.translation(), Eigen::Vector3d(7, 8, 9));  // later duplicate wins
  EXPECT_EQ(t[2].T_world_cam.translation(), Eigen::Vector3d(4, 5, 6));
  // qw = 2 normalises to the identity; (0 0 1 0) is a half turn about z.
  EXPECT_TRUE(t[0].T_world_cam.linear().isApprox(Eigen::Matrix3d::Identity(), 1e-15));
  EXPECT_TRUE(t[2].T_world_cam.linear().isApprox(Eigen::Vector3d(-1, -1, 1).asDiagonal().toDenseMatrix(), 1e-15));
}

TEST(TumTrajectoryRead, RotationIsTheNormalisedQuaternion) {
  const auto dir = test::tempDir();
  const Eigen::Quaterniond q(0.3, -0.2, 0.6, 0.1);  // not unit on purpose
  const std::string path = writeText(dir, "traj.txt",
                                     fmt::format("0.5 1 2 3 {:.17g} {:.17g} {:.17g} {:.17g}\n", q.x(), q.y(), q.z(), q.w()));
  const Trajectory t = readTumTrajectory(path);
  ASSERT_EQ(t.size(), 1u);
  EXPECT_TRUE(t[0].T_world_cam.linear().isApprox(q.normalized().toRotationMatrix(), 1e-14));
  EXPECT_TRUE(se3::isValid(t[0].T_world_cam, 1e-12));
}

TEST(TumTrajectoryRead, ZeroQuaternionGivesIdentityLikeTransform44) {
  const auto dir = test::tempDir();
  const Trajectory t = readTumTrajectory(writeText(dir, "traj.txt", "1 1 2 3 0 0 0 0\n"));
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].T_world_cam.linear(), Eigen::Matrix3d::Identity());
}

TEST(TumTrajectoryRead, ParsesPythonFloatForms) {
  const auto dir = test::tempDir();
  const Trajectory t = readTumTrajectory(writeText(dir, "traj.txt", "+1.5e3 -.5 +2. 1E-2 0 0 0 1\n"));
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].timestamp, 1500.0);
  EXPECT_EQ(t[0].T_world_cam.translation(), Eigen::Vector3d(-0.5, 2.0, 0.01));
}

TEST(TumTrajectoryRead, BadInputIsAnErrorNamingFileAndLine) {
  const auto dir = test::tempDir();
  EXPECT_NE(errorOf((dir / "missing.txt").string()).find("missing.txt"), std::string::npos);
  EXPECT_NE(errorOf((dir / "missing.txt").string()).find("is missing"), std::string::npos);
  EXPECT_NE(errorOf(dir.string()).find("is a folder, not a file"), std::string::npos);

  const std::string empty = writeText(dir, "empty.txt", "");
  EXPECT_NE(errorOf(empty).find("holds no pose"), std::string::npos);
  const std::string comments = writeText(dir, "comments.txt", "# nothing\n# here\n\n");
  EXPECT_NE(errorOf(comments).find("holds no pose"), std::string::npos);

  const std::string bad_number = writeText(dir, "bad_number.txt", "1 0 0 0 0 0 0 1\n2 0 0 x 0 0 0 1\n");
  const std::string message = errorOf(bad_number);
  EXPECT_NE(message.find("bad_number.txt"), std::string::npos) << message;
  EXPECT_NE(message.find("line 2"), std::string::npos) << message;
  EXPECT_NE(message.find("'x'"), std::string::npos) << message;

  const std::string short_line = writeText(dir, "short.txt", "# c\n1 0 0 0 0 0 1\n");
  EXPECT_NE(errorOf(short_line).find("line 2"), std::string::npos);
  EXPECT_NE(errorOf(writeText(dir, "nan.txt", "1 nan 0 0 0 0 0 1\n")).find("not finite"), std::string::npos);
  EXPECT_NE(errorOf(writeText(dir, "garbage.txt", "1 0.5m 0 0 0 0 0 1\n")).find("not a number"), std::string::npos);
  EXPECT_NE(errorOf(writeText(dir, "plusminus.txt", "1 +-1 0 0 0 0 0 1\n")).find("not a number"), std::string::npos);
}

Trajectory sampleTrajectory() {
  Trajectory t;
  for (int i = 0; i < 5; ++i) {
    Vector6d xi;
    xi << 0.3 * i, -0.1 * i, 1.0 + 0.05 * i, 0.2 * i, -0.15 * i, 0.1;
    t.push_back({1305031102.160407 + 0.033 * i, se3::exp(xi)});
  }
  return t;
}

TEST(TumTrajectoryWrite, RoundTripsAtomicallyWithHeader) {
  const auto dir = test::tempDir();
  const std::string path = (dir / "out.txt").string();
  const Trajectory written = sampleTrajectory();
  writeTumTrajectory(path, written, "estimated by rgbdslam\nsecond line");
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));

  std::ifstream in(path);
  std::string first, second, data;
  std::getline(in, first);
  std::getline(in, second);
  std::getline(in, data);
  EXPECT_EQ(first, "# estimated by rgbdslam");
  EXPECT_EQ(second, "# second line");
  EXPECT_EQ(data.substr(0, data.find(' ')), "1305031102.160407");  // 6 decimals

  const Trajectory read = readTumTrajectory(path);
  ASSERT_EQ(read.size(), written.size());
  for (std::size_t i = 0; i < read.size(); ++i) {
    EXPECT_NEAR(read[i].timestamp, written[i].timestamp, 1e-6);
    EXPECT_LT((read[i].T_world_cam.translation() - written[i].T_world_cam.translation()).norm(), 2e-9);
    EXPECT_LT((read[i].T_world_cam.linear() - written[i].T_world_cam.linear()).norm(), 1e-8);
  }
}

TEST(TumTrajectoryWrite, FailsClearlyAndLeavesNoPartialFile) {
  const auto dir = test::tempDir();
  EXPECT_THROW(writeTumTrajectory((dir / "no_such_dir" / "out.txt").string(), sampleTrajectory()), Error);
  Trajectory bad = sampleTrajectory();
  bad[2].T_world_cam.translation().x() = std::nan("");
  const std::string path = (dir / "bad.txt").string();
  EXPECT_THROW(writeTumTrajectory(path, bad), Error);
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
}

TEST(InterpolatePose, GeodesicBetweenBracketingSamples) {
  Trajectory t;
  Eigen::Isometry3d A = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d B = Eigen::Isometry3d::Identity();
  B.translation() = Eigen::Vector3d(1.0, 2.0, 0.0);
  B.linear() = Eigen::AngleAxisd(0.8, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  t.push_back({10.0, A});
  t.push_back({10.2, B});
  t.push_back({11.0, A});

  Eigen::Isometry3d T;
  ASSERT_TRUE(interpolatePose(t, 10.2, T));  // exact sample
  EXPECT_TRUE(T.isApprox(B, 1e-15));
  ASSERT_TRUE(interpolatePose(t, 10.05, T));
  EXPECT_TRUE(T.isApprox(se3::interpolate(A, B, 0.25), 1e-12));
  EXPECT_NEAR(Eigen::AngleAxisd(T.linear()).angle(), 0.2, 1e-12);

  EXPECT_FALSE(interpolatePose(t, 9.99, T));   // before the first sample
  EXPECT_FALSE(interpolatePose(t, 11.01, T));  // after the last
  EXPECT_FALSE(interpolatePose(t, 10.5, T));   // 0.8 s gap > 0.5 s
  EXPECT_TRUE(interpolatePose(t, 10.5, T, 1.0));
  EXPECT_FALSE(interpolatePose(Trajectory{}, 10.0, T));
}

}  // namespace
}  // namespace rgbdslam
