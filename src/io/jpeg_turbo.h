#pragma once
// JPEG colour by libjpeg-turbo's TurboJPEG API, decoded straight into packed RGB rows (issue 13: the reader thread's
// decoding competes with tracking for the cores). Through OpenCV a 640x480 7-Scenes frame was decoded to BGR in a
// new image, then converted to RGB by another pass: 4.8 ms (bench_io) against ~2 here, with the same library doing
// the decompression, so the same pixels. Any file this path declines (a warning or error of libjpeg, a CMYK
// image, over the pixel limit) goes to the general decoder (OpenCV), which also gives the error messages.
#include <cstdint>
#include <optional>
#include <string_view>

namespace rgbdslam::jpeg {

struct Header {
  int width = 0, height = 0;
  /// libjpeg read the header without a warning (e.g. of stray bytes before a marker, which it skips) and can
  /// decode the image to RGB (not CMYK): decodeRgb may be tried.
  bool clean = false;
};

/// The size of the JPEG image `file` as libjpeg (the library OpenCV's decoder uses too) reads its header, or
/// nothing when it finds no frame header. The size comes with a warning too: it is what a decoder would allocate.
std::optional<Header> readHeader(std::string_view file);

/// Decodes `file` (whose clean header gave `header`) into `rgb`: header.height rows of header.width * 3 bytes, R, G, B.
/// False on any error or warning (libjpeg-turbo stops at the first; `rgb` is then partly written).
bool decodeRgb(std::string_view file, const Header& header, std::uint8_t* rgb);

}  // namespace rgbdslam::jpeg
