#include "rgbdslam/io/image_io.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/file_io.h"
#include "jpeg_turbo.h"
#include "png_inflate.h"

namespace rgbdslam {
namespace {

namespace fs = std::filesystem;

bool startsWith(const std::string& bytes, std::string_view prefix) {
  return bytes.size() >= prefix.size() && std::string_view(bytes).substr(0, prefix.size()) == prefix;
}

const std::string_view kPngSignature("\x89PNG\r\n\x1a\n", 8);

// libpng and libjpeg decode a truncated file partially (with only a warning), so imdecode alone
// would hand back an image whose lower part is garbage. The end markers tell complete files apart.
bool looksComplete(const std::string& bytes) {
  if (startsWith(bytes, kPngSignature)) {
    // The IEND chunk: zero length, type "IEND", and its fixed CRC.
    static const std::string_view iend("\0\0\0\0IEND\xae\x42\x60\x82", 12);
    return std::string_view(bytes).rfind(iend) != std::string_view::npos;
  }
  if (startsWith(bytes, "\xff\xd8")) {
    // The last start-of-scan (FFDA) must be followed by an end-of-image (FFD9). Searching after the
    // last SOS skips the EOI of an embedded EXIF thumbnail; entropy-coded data never contains FFD9.
    const std::size_t sos = bytes.rfind("\xff\xda");
    return sos != std::string::npos && bytes.find("\xff\xd9", sos) != std::string::npos;
  }
  return true;  // other formats: rely on the decoder
}

std::string describeType(const cv::Mat& m) {
  const int depth = m.depth();
  const char* bits = depth == CV_8U ? "8-bit" : depth == CV_16U ? "16-bit" : depth == CV_32F ? "32-bit float" : "non-8/16-bit";
  return fmt::format("{} {}-channel", bits, m.channels());
}

std::uint32_t bigEndian(const std::string& b, std::size_t at, int bytes) {
  std::uint32_t v = 0;
  for (int i = 0; i < bytes; ++i) v = (v << 8) | static_cast<unsigned char>(b[at + i]);
  return v;
}

/// What the header says before decoding, so that a header claiming a huge image is refused instead of allocated:
/// a PNG's IHDR size, or a JPEG's header as libjpeg's own marker reader (jpeg_turbo.h) reads it, as the decoder
/// will (a hand-made parser stopped at stray bytes between markers, which libjpeg skips, and OpenCV then
/// allocated the 37888 x 23304 image a fuzzed header claimed: 2.6 GB). 0 x 0 when the header does not say.
struct EncodedHeader {
  std::uint32_t width = 0, height = 0;
  std::optional<jpeg::Header> jpeg;  ///< a JPEG's, for the fast path
};

EncodedHeader readEncodedHeader(const std::string& bytes) {
  EncodedHeader out;
  if (startsWith(bytes, kPngSignature) && bytes.size() >= 24 && bytes.compare(12, 4, "IHDR") == 0) {
    out.width = bigEndian(bytes, 16, 4), out.height = bigEndian(bytes, 20, 4);
  } else if (startsWith(bytes, "\xff\xd8")) {
    out.jpeg = jpeg::readHeader(bytes);
    if (out.jpeg) out.width = std::uint32_t(out.jpeg->width), out.height = std::uint32_t(out.jpeg->height);
  }
  return out;
}

/// What every decoder may assume: bytes, a size within the limits, an end marker. Returns the header it read.
EncodedHeader checkEncoded(const std::string& path, const std::string& bytes) {
  if (bytes.empty()) fail("image '{}' is empty (0 bytes)", path);
  EncodedHeader header = readEncodedHeader(bytes);
  const std::uint32_t w = header.width, h = header.height;
  if (w > kMaxImageSide || h > kMaxImageSide || std::uint64_t(w) * h > kMaxImagePixels)
    fail("image '{}' claims to be {}x{} pixels; at most {}x{} and {} Mpixel are read", path, w, h, kMaxImageSide,
         kMaxImageSide, kMaxImagePixels >> 20);
  if (!looksComplete(bytes)) fail("image '{}' is truncated (no end marker)", path);
  return header;
}

/// The general decoder (any format OpenCV reads), after checkEncoded.
cv::Mat decode(const std::string& path, const std::string& bytes) {
  cv::Mat image;
  try {
    image = cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8UC1, const_cast<char*>(bytes.data())),
                         cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    fail("image '{}' is corrupt or truncated: {}", path, e.what());
  }
  if (image.empty()) fail("image '{}' is corrupt or truncated (cannot be decoded)", path);
  if (image.cols > int(kMaxImageSide) || image.rows > int(kMaxImageSide))
    fail("image '{}' is {}x{} pixels; at most {}x{} are read", path, image.cols, image.rows, kMaxImageSide, kMaxImageSide);
  return image;
}

std::string encode(const std::string& path, const cv::Mat& image) {
  std::vector<uchar> buffer;
  bool ok = false;
  try {
    ok = cv::imencode(".png", image, buffer);
  } catch (const cv::Exception& e) {
    fail("cannot encode '{}' as PNG: {}", path, e.what());
  }
  if (!ok) fail("cannot encode '{}' as PNG", path);
  return std::string(buffer.begin(), buffer.end());
}

}  // namespace

DepthImage readDepth(const std::string& path, const DepthEncoding& encoding) {
  const std::string bytes = readFileBytes(path, kMaxImageFileBytes);
  if (!bytes.empty() && !startsWith(bytes, kPngSignature))
    fail("depth image '{}' is not a PNG (depth must be a 16-bit single-channel PNG)", path);
  if (!(encoding.scale > 0)) fail("depth scale {} for '{}' must be positive", encoding.scale, path);
  const float to_metres = static_cast<float>(1.0 / encoding.scale);
  checkEncoded(path, bytes);
  if (const auto png = png::decode(bytes, kMaxImagePixels); png && png->bit_depth == 16 && png->channels == 1) {
    DepthImage depth(png->width, png->height);
    const bool only_zero_invalid =
        std::all_of(encoding.invalid.begin(), encoding.invalid.end(), [](std::uint16_t v) { return v == 0; });
    const auto raw = [](const std::uint8_t* src, int u) {  // PNG samples are big-endian
      return std::uint16_t(src[2 * u] << 8 | src[2 * u + 1]);
    };
    for (int v = 0; v < depth.height(); ++v) {
      const std::uint8_t* src = png->row(v);
      float* dst = depth.row(v);
      // One multiply per pixel (0 scales to 0), then each other invalid value zeroed by a pass of its own: both
      // loops vectorise, where a test of the list per pixel did not (0.6 ms of a 7-Scenes frame, invalid 65535).
      for (int u = 0; u < depth.width(); ++u) dst[u] = float(raw(src, u)) * to_metres;
      if (only_zero_invalid) continue;
      for (const std::uint16_t invalid : encoding.invalid)
        if (invalid != 0)
          for (int u = 0; u < depth.width(); ++u) dst[u] = raw(src, u) == invalid ? 0.0f : dst[u];
    }
    return depth;
  }
  const cv::Mat raw = decode(path, bytes);
  if (raw.type() != CV_16UC1)
    fail("depth image '{}' is {}, expected 16-bit single-channel", path, describeType(raw));
  DepthImage depth(raw.cols, raw.rows);
  for (int v = 0; v < raw.rows; ++v) {
    const auto* src = raw.ptr<std::uint16_t>(v);
    float* dst = depth.row(v);
    for (int u = 0; u < raw.cols; ++u) dst[u] = encoding.isInvalid(src[u]) ? 0.0f : src[u] * to_metres;
  }
  return depth;
}

const char* pngInflater() { return png::inflaterName(png::Inflater::kFastest); }

ColourImage readColour(const std::string& path) {
  const std::string bytes = readFileBytes(path, kMaxImageFileBytes);
  const EncodedHeader header = checkEncoded(path, bytes);
  if (const auto png = png::decode(bytes, kMaxImagePixels); png && png->bit_depth == 8) {
    ColourImage colour(png->width, png->height);
    const int channels = png->channels;
    static_assert(sizeof(Rgb8) == 3, "Rgb8 is three packed bytes");
    for (int v = 0; v < colour.height(); ++v) {
      const std::uint8_t* src = png->row(v);
      Rgb8* dst = colour.row(v);
      if (channels == 3) {  // RGB in the file, as stored
        std::memcpy(static_cast<void*>(dst), src, png->row_bytes);
        continue;
      }
      for (int u = 0; u < colour.width(); ++u, src += channels)
        dst[u] = channels == 1 ? Rgb8{src[0], src[0], src[0]} : Rgb8{src[0], src[1], src[2]};  // grey or RGBA
    }
    return colour;
  }
  if (header.jpeg && header.jpeg->clean) {  // its size passed checkEncoded
    ColourImage colour(header.jpeg->width, header.jpeg->height);
    if (jpeg::decodeRgb(bytes, *header.jpeg, reinterpret_cast<std::uint8_t*>(colour.data()))) return colour;
  }
  const cv::Mat image = decode(path, bytes);
  if (image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3 && image.channels() != 4))
    fail("colour image '{}' is {}, expected 8-bit grey, BGR or BGRA", path, describeType(image));
  ColourImage colour(image.cols, image.rows);
  const int channels = image.channels();
  for (int v = 0; v < image.rows; ++v) {
    const std::uint8_t* src = image.ptr<std::uint8_t>(v);
    Rgb8* dst = colour.row(v);
    for (int u = 0; u < image.cols; ++u, src += channels)
      dst[u] = channels == 1 ? Rgb8{src[0], src[0], src[0]} : Rgb8{src[2], src[1], src[0]};  // OpenCV is BGR
  }
  return colour;
}

void writeDepth(const std::string& path, const DepthImage& depth, double scale) {
  if (depth.empty()) fail("cannot write '{}': depth image is empty", path);
  if (!(scale > 0)) fail("cannot write '{}': depth scale {} must be positive", path, scale);
  cv::Mat raw(depth.height(), depth.width(), CV_16UC1);
  for (int v = 0; v < depth.height(); ++v) {
    const float* src = depth.row(v);
    auto* dst = raw.ptr<std::uint16_t>(v);
    for (int u = 0; u < depth.width(); ++u) {
      const double value = std::round(static_cast<double>(src[u]) * scale);  // NaN fails both tests below
      dst[u] = value >= 1.0 && value <= 65535.0 ? static_cast<std::uint16_t>(value) : 0;
    }
  }
  writeFileAtomic(path, encode(path, raw));
}

void writeColour(const std::string& path, const ColourImage& colour) {
  if (colour.empty()) fail("cannot write '{}': colour image is empty", path);
  cv::Mat bgr(colour.height(), colour.width(), CV_8UC3);
  for (int v = 0; v < colour.height(); ++v) {
    const Rgb8* src = colour.row(v);
    auto* dst = bgr.ptr<std::uint8_t>(v);
    for (int u = 0; u < colour.width(); ++u) {
      dst[3 * u + 0] = src[u].b;
      dst[3 * u + 1] = src[u].g;
      dst[3 * u + 2] = src[u].r;
    }
  }
  writeFileAtomic(path, encode(path, bgr));
}

}  // namespace rgbdslam
