// Image I/O: depth/colour round trips, channel order against OpenCV, and every unreadable-file case.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <libdeflate.h>
#include <turbojpeg.h>

#include <opencv2/imgcodecs.hpp>
#include <random>

#include "rgbdslam/core/error.h"
#include "io/jpeg_turbo.h"
#include "io/png_inflate.h"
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

namespace {

/// A PNG written here, row filter by row filter (PNG spec. Sect. 9.2, forward), so that the fast reader meets
/// each filter type; its pixels are checked against OpenCV's decoder (libpng).
std::string handMadePng(int w, int h, int bit_depth, int colour_type, const std::vector<std::uint8_t>& pixels,
                        const std::vector<int>& filters, bool text_between_idats = false) {
  const int channels = colour_type == 0 ? 1 : colour_type == 2 ? 3 : 4;
  const std::size_t bpp = std::size_t(channels) * bit_depth / 8, row_bytes = std::size_t(w) * bpp;
  std::vector<std::uint8_t> raw;
  for (int v = 0; v < h; ++v) {
    const std::uint8_t* row = pixels.data() + std::size_t(v) * row_bytes;
    const std::uint8_t* up = v > 0 ? row - row_bytes : nullptr;
    const int f = filters[std::size_t(v) % filters.size()];
    raw.push_back(std::uint8_t(f));
    for (std::size_t i = 0; i < row_bytes; ++i) {
      const int a = i >= bpp ? row[i - bpp] : 0, b = up ? up[i] : 0, c = up && i >= bpp ? up[i - bpp] : 0;
      const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
      const int predictor = f == 0 ? 0 : f == 1 ? a : f == 2 ? b : f == 3 ? (a + b) / 2 : (pa <= pb && pa <= pc ? a : pb <= pc ? b : c);
      raw.push_back(std::uint8_t(row[i] - predictor));
    }
  }
  libdeflate_compressor* c = libdeflate_alloc_compressor(6);
  std::vector<std::uint8_t> z(libdeflate_zlib_compress_bound(c, raw.size()));
  z.resize(libdeflate_zlib_compress(c, raw.data(), raw.size(), z.data(), z.size()));
  libdeflate_free_compressor(c);
  std::string png("\x89PNG\r\n\x1a\n", 8);
  const auto chunk = [&](const char* type, const std::string& data) {
    const auto be = [](std::uint32_t x) { return std::string{char(x >> 24), char(x >> 16), char(x >> 8), char(x)}; };
    const std::string body = std::string(type, 4) + data;
    png += be(std::uint32_t(data.size())) + body + be(libdeflate_crc32(0, body.data(), body.size()));
  };
  const auto be32 = [](std::uint32_t x) { return std::string{char(x >> 24), char(x >> 16), char(x >> 8), char(x)}; };
  chunk("IHDR", be32(std::uint32_t(w)) + be32(std::uint32_t(h)) + std::string{char(bit_depth), char(colour_type), 0, 0, 0});
  const std::string text("Comment\0an ancillary chunk to skip", 34);
  if (!text_between_idats) chunk("tEXt", text);
  // Two IDAT chunks: the stream may be split anywhere (but the chunks must be consecutive).
  const std::string zs(z.begin(), z.end());
  chunk("IDAT", zs.substr(0, zs.size() / 3));
  if (text_between_idats) chunk("tEXt", text);
  chunk("IDAT", zs.substr(zs.size() / 3));
  chunk("IEND", "");
  return png;
}

}  // namespace

TEST(ImageIo, FastPngReaderEqualsOpenCvOnEveryFilterAndLayout) {
  std::mt19937 rng(7);
  unsigned filters_seen = 0;
  for (const auto& [bit_depth, colour_type] : std::vector<std::pair<int, int>>{{16, 0}, {8, 0}, {8, 2}, {8, 6}})
    for (const auto& [w, h] : std::vector<std::pair<int, int>>{{1, 1}, {3, 5}, {64, 21}, {640, 7}}) {
      const int channels = colour_type == 0 ? 1 : colour_type == 2 ? 3 : 4;
      const std::size_t bytes = std::size_t(w) * h * channels * bit_depth / 8;
      std::vector<std::uint8_t> pixels(bytes);
      // Smooth ramps with noise: every predictor has something to predict.
      for (std::size_t i = 0; i < bytes; ++i) pixels[i] = std::uint8_t((i * 7) / 5 + rng() % 9);
      for (const std::vector<int>& filters : std::vector<std::vector<int>>{{0}, {1}, {2}, {3}, {4}, {4, 3, 2, 1, 0}}) {
        const std::string file = handMadePng(w, h, bit_depth, colour_type, pixels, filters);
        const std::string where = fmt::format("{}-bit type {} {}x{} filters {}", bit_depth, colour_type, w, h, filters[0]);
        for (const png::Inflater inflater : png::inflaters()) {
          const auto fast = png::decode(file, 1u << 30, inflater);
          ASSERT_TRUE(fast) << where << " " << png::inflaterName(inflater);
          filters_seen |= fast->filters_seen;
          ASSERT_EQ(fast->width, w);
          ASSERT_EQ(fast->height, h);
          ASSERT_EQ(fast->channels, channels);
          ASSERT_EQ(fast->row_bytes, bytes / h);
          for (int v = 0; v < h; ++v)
            ASSERT_TRUE(std::equal(fast->row(v), fast->row(v) + fast->row_bytes, pixels.begin() + v * (bytes / h)))
                << where << " row " << v << " " << png::inflaterName(inflater);
        }
        // libpng agrees (OpenCV hands back BGR(A) and 16-bit samples in host order).
        const cv::Mat ref = cv::imdecode(cv::Mat(1, int(file.size()), CV_8UC1, const_cast<char*>(file.data())), cv::IMREAD_UNCHANGED);
        ASSERT_EQ(ref.cols, w) << where;
        ASSERT_EQ(ref.channels(), channels) << where;
        for (int v = 0; v < h; ++v)
          for (int u = 0; u < w; ++u)
            for (int c = 0; c < channels; ++c) {
              const std::size_t i = (std::size_t(v) * w + u) * channels + c;
              const int cv_c = channels >= 3 && c < 3 ? 2 - c : c;
              if (bit_depth == 16)
                ASSERT_EQ(ref.ptr<std::uint16_t>(v)[u], pixels[2 * i] << 8 | pixels[2 * i + 1]) << where;
              else
                ASSERT_EQ(ref.ptr<std::uint8_t>(v)[u * channels + cv_c], pixels[i]) << where;
            }
      }
    }
  EXPECT_EQ(filters_seen, 0x1fu);
}

TEST(ImageIo, FastPngReaderLeavesEveryDamagedOrUncommonFileToTheGeneralDecoder) {
  std::vector<std::uint8_t> pixels(32 * 8 * 2);
  for (std::size_t i = 0; i < pixels.size(); ++i) pixels[i] = std::uint8_t(i * 3);
  const std::string good = handMadePng(32, 8, 16, 0, pixels, {1, 4});
  ASSERT_TRUE(png::decode(good, 1u << 30));
  std::vector<std::pair<std::string, std::string>> bad;
  for (std::size_t cut : {good.size() - 1, good.size() - 12, good.size() / 2, std::size_t(40), std::size_t(8)})
    bad.emplace_back("cut at " + std::to_string(cut), good.substr(0, cut));
  for (std::size_t at : {std::size_t(20), std::size_t(40), good.size() / 2, good.size() - 20}) {
    std::string flipped = good;
    flipped[at] = char(flipped[at] ^ 0x10);  // every chunk's CRC catches it
    bad.emplace_back("byte flipped at " + std::to_string(at), flipped);
  }
  // Valid CRCs, wrong content: a filter type 5, a stream one row short, an interlaced or a palette image.
  bad.emplace_back("filter type 5", handMadePng(32, 8, 16, 0, pixels, {1, 5}));
  bad.emplace_back("IDAT chunks apart", handMadePng(32, 8, 16, 0, pixels, {1}, /*text_between_idats=*/true));
  bad.emplace_back("short stream", [&] {
    std::vector<std::uint8_t> fewer(pixels.begin(), pixels.end() - 64);
    std::string s = handMadePng(32, 7, 16, 0, fewer, {1});
    s[16 + 7] = 8;  // IHDR height 7 -> 8, with its CRC made right again
    const std::string body = s.substr(12, 17);
    const std::uint32_t crc = libdeflate_crc32(0, body.data(), body.size());
    for (int k = 0; k < 4; ++k) s[29 + k] = char(crc >> (24 - 8 * k));
    return s;
  }());
  // An IHDR height changed to `h`, with its CRC made right again.
  const auto withHeight = [](std::string s, int h) {
    s[16 + 7] = char(h);
    const std::string body = s.substr(12, 17);
    const std::uint32_t crc = libdeflate_crc32(0, body.data(), body.size());
    for (int k = 0; k < 4; ++k) s[29 + k] = char(crc >> (24 - 8 * k));
    return s;
  };
  bad.emplace_back("long stream", withHeight(handMadePng(32, 9, 16, 0, std::vector<std::uint8_t>(32 * 9 * 2, 7), {1}), 8));
  bad.emplace_back("wrong Adler-32", [&] {
    // The stream's last byte (of its Adler-32, just before the last IDAT's CRC), with the chunk's CRC made right.
    std::string s = good;
    const std::size_t iend = s.size() - 12, crc_at = iend - 4, last = crc_at - 1;
    s[last] = char(s[last] ^ 0x01);
    const std::size_t idat = s.rfind("IDAT", last);
    const std::uint32_t crc = libdeflate_crc32(0, s.data() + idat, crc_at - idat);
    for (int k = 0; k < 4; ++k) s[crc_at + k] = char(crc >> (24 - 8 * k));
    return s;
  }());
  for (const png::Inflater inflater : png::inflaters()) {
    ASSERT_TRUE(png::decode(good, 1u << 30, inflater)) << png::inflaterName(inflater);
    for (const auto& [name, file] : bad)
      EXPECT_FALSE(png::decode(file, 1u << 30, inflater)) << name << " " << png::inflaterName(inflater);
    // Over the pixel limit.
    EXPECT_FALSE(png::decode(good, 32 * 8 - 1, inflater));
  }
  // Through readDepth the general decoder decides, as before there was a fast path: an error naming the file,
  // or (libpng only warns about a damaged ancillary chunk) OpenCV's pixels.
  const auto dir = test::tempDir();
  int errors = 0;
  for (std::size_t k = 0; k < bad.size(); ++k) {
    const fs::path p = dir / fmt::format("bad_{}.png", k);
    writeBytes(p, bad[k].second);
    try {
      const DepthImage depth = readDepth(p.string(), DepthEncoding{});
      const cv::Mat ref = cv::imread(p.string(), cv::IMREAD_UNCHANGED);
      ASSERT_EQ(ref.type(), CV_16UC1) << bad[k].first;
      for (int v = 0; v < ref.rows; ++v)
        for (int u = 0; u < ref.cols; ++u) ASSERT_FLOAT_EQ(depth(u, v), ref.at<std::uint16_t>(v, u) / 5000.0f) << bad[k].first;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(p.filename().string()), std::string::npos) << e.what();
      ++errors;
    }
  }
  // All but the flips inside the tEXt chunk and the long stream (libpng only warns about the extra image data).
  EXPECT_GE(errors, int(bad.size()) - 3);
  writeBytes(dir / "good.png", good);
  const DepthImage depth = readDepth((dir / "good.png").string(), DepthEncoding{});
  EXPECT_FLOAT_EQ(depth(1, 0), float(pixels[2] << 8 | pixels[3]) / 5000.0f);
}

namespace {

/// readColour's pixels against OpenCV's decoding of the same file (BGR), every pixel; the file is written to `dir`.
void expectColourEqualsOpenCv(const fs::path& dir, const std::string& name, const std::string& bytes) {
  const fs::path p = dir / name;
  writeBytes(p, bytes);
  const cv::Mat ref = cv::imread(p.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(ref.empty()) << name;
  const ColourImage colour = readColour(p.string());
  ASSERT_EQ(colour.width(), ref.cols) << name;
  ASSERT_EQ(colour.height(), ref.rows) << name;
  int differing = 0;
  for (int v = 0; v < ref.rows; ++v)
    for (int u = 0; u < ref.cols; ++u) {
      const cv::Vec3b bgr = ref.at<cv::Vec3b>(v, u);
      differing += !(colour(u, v) == Rgb8{bgr[2], bgr[1], bgr[0]});
    }
  EXPECT_EQ(differing, 0) << name;
}

/// The TurboJPEG path itself takes the file and gives OpenCV's pixels (readColour would fall back otherwise).
void expectFastJpegPath(const std::string& name, const std::string& bytes) {
  const auto header = jpeg::readHeader(bytes);
  ASSERT_TRUE(header && header->clean) << name;
  std::vector<std::uint8_t> rgb(std::size_t(header->width) * header->height * 3);
  ASSERT_TRUE(jpeg::decodeRgb(bytes, *header, rgb.data())) << name;
  const cv::Mat ref = cv::imdecode(cv::Mat(1, int(bytes.size()), CV_8UC1, const_cast<char*>(bytes.data())), cv::IMREAD_COLOR);
  ASSERT_EQ(ref.cols, header->width) << name;
  ASSERT_EQ(ref.rows, header->height) << name;
  for (int v = 0; v < ref.rows; ++v)
    for (int u = 0; u < ref.cols; ++u)
      for (int c = 0; c < 3; ++c)
        ASSERT_EQ(rgb[(std::size_t(v) * ref.cols + u) * 3 + c], ref.at<cv::Vec3b>(v, u)[2 - c]) << name << " " << u << "," << v;
}

std::string encodeJpeg(const cv::Mat& image, std::vector<int> params) {
  std::vector<uchar> buffer;
  EXPECT_TRUE(cv::imencode(".jpg", image, buffer, params));
  return std::string(buffer.begin(), buffer.end());
}

}  // namespace

// The TurboJPEG path (jpeg_turbo.h) gives OpenCV's pixels: colour with and without chroma subsampling, odd sizes,
// grey; a file with damaged entropy-coded data (libjpeg warns) goes to OpenCV, which decides as before.
TEST(ImageIo, JpegColourEqualsOpenCvOnEveryPixel) {
  const auto dir = test::tempDir();
  std::mt19937 rng(3);
  cv::Mat colour(61, 97, CV_8UC3);
  for (int v = 0; v < colour.rows; ++v)
    for (int u = 0; u < colour.cols; ++u)
      colour.at<cv::Vec3b>(v, u) = cv::Vec3b(std::uint8_t(2 * u + rng() % 16), std::uint8_t(3 * v + rng() % 16),
                                              std::uint8_t((u * v) % 256));
  cv::Mat grey;
  cv::extractChannel(colour, grey, 1);
  expectColourEqualsOpenCv(dir, "q90.jpg", encodeJpeg(colour, {cv::IMWRITE_JPEG_QUALITY, 90}));
  expectFastJpegPath("q90.jpg", encodeJpeg(colour, {cv::IMWRITE_JPEG_QUALITY, 90}));
  expectFastJpegPath("progressive.jpg", encodeJpeg(colour, {cv::IMWRITE_JPEG_PROGRESSIVE, 1}));
  expectFastJpegPath("grey.jpg", encodeJpeg(grey, {}));
  // Other chroma subsamplings than OpenCV 4.6 writes (4:2:0), by TurboJPEG's encoder.
  for (const auto& [sampling, name] : std::vector<std::pair<int, std::string>>{{TJSAMP_444, "444.jpg"}, {TJSAMP_422, "422.jpg"}}) {
    tjhandle encoder = tjInitCompress();
    unsigned char* jpeg = nullptr;
    unsigned long size = 0;
    ASSERT_EQ(tjCompress2(encoder, colour.data, colour.cols, int(colour.step), colour.rows, TJPF_BGR, &jpeg, &size,
                          sampling, 75, 0), 0) << name;
    expectColourEqualsOpenCv(dir, name, std::string(reinterpret_cast<const char*>(jpeg), size));
    expectFastJpegPath(name, std::string(reinterpret_cast<const char*>(jpeg), size));
    tjFree(jpeg);
    tjDestroy(encoder);
  }
  expectColourEqualsOpenCv(dir, "progressive.jpg", encodeJpeg(colour, {cv::IMWRITE_JPEG_PROGRESSIVE, 1}));
  expectColourEqualsOpenCv(dir, "grey.jpg", encodeJpeg(grey, {}));
  std::string damaged = encodeJpeg(colour, {cv::IMWRITE_JPEG_QUALITY, 90});
  const std::size_t sos = damaged.rfind("\xff\xda");
  ASSERT_NE(sos, std::string::npos);
  for (std::size_t i = sos + 40; i < sos + 60; ++i) damaged[i] = char(0x5a);  // inside the scan, end marker kept
  const fs::path p = dir / "damaged.jpg";
  writeBytes(p, damaged);
  const cv::Mat ref = cv::imread(p.string(), cv::IMREAD_COLOR);
  if (ref.empty()) {
    EXPECT_NE(errorOf([&] { readColour(p.string()); }).find("damaged.jpg"), std::string::npos);
  } else {
    expectColourEqualsOpenCv(dir, "damaged.jpg", damaged);
  }
}

TEST(ImageIo, Real7ScenesJpegFramesEqualOpenCv) {
  RGBDSLAM_REQUIRE_DATA(seven, "7scenes_500");
  const auto dir = test::tempDir();
  for (const char* name : {"frame-000000.color.jpg", "frame-000250.color.jpg", "frame-000499.color.jpg"}) {
    const fs::path p = fs::path(seven) / "rgb" / name;
    if (!fs::exists(p)) continue;
    expectColourEqualsOpenCv(dir, name, readFileBytes(p.string()));
    expectFastJpegPath(name, readFileBytes(p.string()));
  }
}

// A fuzzed JPEG (fuzz_image): stray bytes before a marker, which libjpeg skips, hid its frame header from the
// hand-made header parser, so OpenCV allocated the 37888 x 23304 image it claimed (2.6 GB). The size is now read
// by libjpeg's own marker reader and refused before any decoding.
TEST(ImageIo, JpegClaimingAHugeSizeBehindStrayBytesIsRefusedByName) {
  const auto dir = test::tempDir();
  std::string jpeg = encodeJpeg(cv::Mat(16, 24, CV_8UC3, cv::Scalar(10, 200, 30)), {});
  const std::size_t sof = jpeg.find("\xff\xc0");
  ASSERT_NE(sof, std::string::npos);
  const auto put16 = [&](std::size_t at, int v) { jpeg[at] = char(v >> 8), jpeg[at + 1] = char(v & 0xff); };
  put16(sof + 5, 23304);  // height
  put16(sof + 7, 37888);  // width
  jpeg.insert(sof, std::string(23, '\x07'));  // stray bytes before the frame header
  const fs::path p = dir / "huge.jpg";
  writeBytes(p, jpeg);
  // First a file whose header read fails (a scan before any frame header; fuzz_image found it): the decoder's
  // state must not carry over into the next file's header read, which with a TurboJPEG handle kept per thread
  // failed too, so the size check was skipped.
  writeBytes(dir / "no_frame.jpg", std::string("\xff\xd8\x24\xff\xda\xff\xd9", 7));
  EXPECT_NE(errorOf([&] { readColour((dir / "no_frame.jpg").string()); }).find("no_frame.jpg"), std::string::npos);
  const std::string message = errorOf([&] { readColour(p.string()); });
  EXPECT_NE(message.find("huge.jpg"), std::string::npos) << message;
  EXPECT_NE(message.find("37888x23304"), std::string::npos) << message;
  // Within the limits, the same stray bytes are only a warning: the general decoder reads the image.
  std::string small = encodeJpeg(cv::Mat(16, 24, CV_8UC3, cv::Scalar(10, 200, 30)), {});
  small.insert(small.find("\xff\xc0"), std::string(23, '\x07'));
  const auto header = jpeg::readHeader(small);
  ASSERT_TRUE(header);
  EXPECT_FALSE(header->clean);
  EXPECT_EQ(header->width, 24);
  expectColourEqualsOpenCv(dir, "stray.jpg", small);
}
