#pragma once
// PNG pixels by libdeflate: the common layouts of RGB-D data (non-interlaced 8-bit grey, RGB, RGBA; 16-bit grey)
// decoded with a whole-buffer inflate that is ~2x faster than zlib's streaming one, which was most of an
// image's decoding time (issue 13: decoding on the reader thread competes with tracking for the cores).
// Anything else, and any file this reader finds wrong, goes to the general decoder (OpenCV), which also gives
// the error messages: this path only ever returns complete, checked pixels or nothing.
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

namespace rgbdslam::png {

struct Pixels {
  int width = 0, height = 0;
  int channels = 0;   ///< 1 grey, 3 RGB, 4 RGBA
  int bit_depth = 0;  ///< 8 or 16 (16: grey only, samples big-endian as in the file)
  std::vector<std::uint8_t> bytes;  ///< rows of width * channels * bit_depth / 8 bytes, unfiltered
  unsigned filters_seen = 0;        ///< bit f set when a row used filter type f (0 None .. 4 Paeth)
};

/// The pixels of `file` (a whole PNG), or nothing when the file is not of a layout above or is not valid: a
/// chunk's CRC, the zlib stream (its Adler-32 too), its exact size, every filter byte, and IEND are checked.
/// Palette images and images with a tRNS chunk (which the general decoder expands to other layouts) go there.
std::optional<Pixels> decode(std::string_view file, std::uint64_t max_pixels);

}  // namespace rgbdslam::png
