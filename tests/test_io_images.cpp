// Image I/O: depth/colour round trips, channel order against OpenCV, and every unreadable-file case.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/image_io.h"
#include "test_util.h"

using namespace rgbdslam;
namespace fs = std::filesystem;

namespace {

/// The message of the Error that f throws (fails the test when nothing is thrown).
using test::errorOf;

void writeBytes(const fs::path& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::string firstFile(const std::string& folder) {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(folder)) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files.front().string();
}

}  // namespace

TEST(ImageIo, DepthRoundTripRoundsToRawUnitsAndZeroesInvalid) {
  const auto dir = test::tempDir();
  DepthImage depth(4, 3, 0.0f);
  depth(0, 0) = 1.0f;
  depth(1, 0) = 1.23456f;           // -> 6173 raw
  depth(2, 0) = 13.107f;            // 65535 raw: the largest encodable depth
  depth(3, 0) = 14.0f;              // 70000 raw: out of range -> invalid
  depth(0, 1) = -1.0f;              // negative -> invalid
  depth(1, 1) = std::nanf("");      // NaN -> invalid
  depth(2, 1) = 0.00005f;           // rounds to 0 raw
  const std::string path = (dir / "d.png").string();
  writeDepth(path, depth, 5000.0);
  EXPECT_FALSE(fs::exists(path + ".tmp"));

  const cv::Mat raw = cv::imread(path, cv::IMREAD_UNCHANGED);
  ASSERT_EQ(raw.type(), CV_16UC1);
  EXPECT_EQ(raw.at<std::uint16_t>(0, 1), 6173);
  EXPECT_EQ(raw.at<std::uint16_t>(0, 2), 65535);
  EXPECT_EQ(raw.at<std::uint16_t>(0, 3), 0);

  const DepthImage back = readDepth(path, DepthEncoding{});
  ASSERT_EQ(back.width(), 4);
  ASSERT_EQ(back.height(), 3);
  EXPECT_FLOAT_EQ(back(0, 0), 1.0f);
  EXPECT_FLOAT_EQ(back(1, 0), 6173.0f / 5000.0f);
  EXPECT_FLOAT_EQ(back(2, 0), 65535.0f / 5000.0f);
  for (auto [u, v] : {std::pair{3, 0}, {0, 1}, {1, 1}, {2, 1}, {3, 2}}) EXPECT_EQ(back(u, v), 0.0f) << u << "," << v;

  // 7-Scenes encoding: millimetres, 65535 also means "no measurement".
  const DepthImage seven = readDepth(path, DepthEncoding{1000.0, {0, 65535}});
  EXPECT_FLOAT_EQ(seven(0, 0), 5.0f);
  EXPECT_EQ(seven(2, 0), 0.0f);
}

TEST(ImageIo, ColourKeepsRgbOrderAgainstOpenCvBgr) {
  const auto dir = test::tempDir();
  ColourImage colour(2, 1);
  colour(0, 0) = {255, 10, 0};
  colour(1, 0) = {1, 2, 3};
  const std::string path = (dir / "c.png").string();
  writeColour(path, colour);
  const cv::Mat bgr = cv::imread(path, cv::IMREAD_UNCHANGED);
  ASSERT_EQ(bgr.type(), CV_8UC3);
  EXPECT_EQ(bgr.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 10, 255));
  const ColourImage back = readColour(path);
  EXPECT_EQ(back(0, 0), (Rgb8{255, 10, 0}));
  EXPECT_EQ(back(1, 0), (Rgb8{1, 2, 3}));
}

TEST(ImageIo, GreyIsExpandedToRgb) {
  const auto dir = test::tempDir();
  cv::Mat grey(2, 2, CV_8UC1, cv::Scalar(77));
  const std::string path = (dir / "g.png").string();
  ASSERT_TRUE(cv::imwrite(path, grey));
  const ColourImage c = readColour(path);
  EXPECT_EQ(c(1, 1), (Rgb8{77, 77, 77}));
}

TEST(ImageIo, RealTumFrameMatchesOpenCv) {
  RGBDSLAM_REQUIRE_DATA(folder, "tum_fr1_xyz_pair");
  const std::string depth_path = firstFile(folder + "/depth"), rgb_path = firstFile(folder + "/rgb");
  const cv::Mat raw = cv::imread(depth_path, cv::IMREAD_UNCHANGED);
  const cv::Mat bgr = cv::imread(rgb_path, cv::IMREAD_COLOR);
  const DepthImage depth = readDepth(depth_path, DepthEncoding{});
  const ColourImage colour = readColour(rgb_path);
  ASSERT_EQ(depth.width(), 640);
  ASSERT_EQ(colour.height(), 480);
  int valid = 0;
  for (int v = 0; v < 480; v += 7)
    for (int u = 0; u < 640; u += 11) {
      const auto r = raw.at<std::uint16_t>(v, u);
      EXPECT_FLOAT_EQ(depth(u, v), r == 0 ? 0.0f : r / 5000.0f);
      valid += r != 0;
      const cv::Vec3b p = bgr.at<cv::Vec3b>(v, u);
      ASSERT_EQ(colour(u, v), (Rgb8{p[2], p[1], p[0]}));
    }
  EXPECT_GT(valid, 1000);
}

TEST(ImageIo, UnreadableFilesAreErrorsNamingTheFile) {
  RGBDSLAM_REQUIRE_DATA(folder, "tum_fr1_xyz_pair");
  RGBDSLAM_REQUIRE_DATA(seven, "7scenes_500");
  const auto dir = test::tempDir();
  const std::string png = readFileBytes(firstFile(folder + "/depth"));
  const std::string rgb_png = readFileBytes(firstFile(folder + "/rgb"));
  const std::string jpeg = readFileBytes(seven + "/rgb/frame-000000.color.jpg");
  writeBytes(dir / "half_depth.png", png.substr(0, png.size() / 2));
  writeBytes(dir / "half_colour.png", rgb_png.substr(0, rgb_png.size() / 2));
  writeBytes(dir / "half_colour.jpg", jpeg.substr(0, jpeg.size() / 2));
  writeBytes(dir / "garbage.png", "\x89PNG\r\n\x1a\n this is not a png at all");
  writeBytes(dir / "empty.png", "");
  writeBytes(dir / "colour_as_depth.png", rgb_png);
  writeBytes(dir / "jpeg_as_depth.png", jpeg);
  const DepthEncoding tum;
  auto path = [&](const char* name) { return (dir / name).string(); };

  EXPECT_NE(errorOf([&] { readDepth(path("nope.png"), tum); }).find("nope.png' is missing"), std::string::npos);
  EXPECT_NE(errorOf([&] { readColour(path("nope.jpg")); }).find("nope.jpg' is missing"), std::string::npos);
  for (const char* name : {"half_depth.png", "garbage.png", "empty.png", "colour_as_depth.png", "jpeg_as_depth.png"}) {
    const std::string message = errorOf([&] { readDepth(path(name), tum); });
    EXPECT_NE(message.find(name), std::string::npos) << message;
  }
  EXPECT_NE(errorOf([&] { readDepth(path("half_depth.png"), tum); }).find("truncated"), std::string::npos);
  EXPECT_NE(errorOf([&] { readDepth(path("garbage.png"), tum); }).find("truncated"), std::string::npos);
  EXPECT_NE(errorOf([&] { readDepth(path("colour_as_depth.png"), tum); }).find("8-bit 3-channel"), std::string::npos);
  EXPECT_NE(errorOf([&] { readDepth(path("jpeg_as_depth.png"), tum); }).find("not a PNG"), std::string::npos);
  for (const char* name : {"half_colour.png", "half_colour.jpg", "garbage.png", "empty.png"}) {
    const std::string message = errorOf([&] { readColour(path(name)); });
    EXPECT_NE(message.find(name), std::string::npos) << message;
  }
  // The intact files read fine, so the errors above come from the damage.
  writeBytes(dir / "intact_depth.png", png);
  EXPECT_NO_THROW(readDepth(path("intact_depth.png"), tum));
  EXPECT_NO_THROW(readColour(seven + "/rgb/frame-000000.color.jpg"));
}

TEST(ImageIo, WritesAreAtomicAndFailuresNameTheFile) {
  const auto dir = test::tempDir();
  const std::string path = (dir / "out.bin").string();
  writeFileAtomic(path, "first");
  writeFileAtomic(path, "second");
  EXPECT_EQ(readFileBytes(path), "second");
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  const std::string missing_dir = (dir / "no_such_folder" / "x.png").string();
  EXPECT_NE(errorOf([&] { writeColour(missing_dir, ColourImage(2, 2)); }).find("no_such_folder"), std::string::npos);
  EXPECT_NE(errorOf([&] { writeDepth((dir / "e.png").string(), DepthImage(), 5000.0); }).find("e.png"),
            std::string::npos);
}
