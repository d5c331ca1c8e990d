#pragma once
// PNG pixels by a whole-buffer inflate: the common layouts of RGB-D data (non-interlaced 8-bit grey, RGB, RGBA;
// 16-bit grey) decoded by ISA-L's inflate where the build has it (~1.6x faster than libdeflate's on TUM frames),
// else libdeflate's (~2x faster than zlib's streaming one, which was most of an image's decoding time; issue 13:
// decoding on the reader thread competes with tracking for the cores).
// Anything else, and any file this reader finds wrong, goes to the general decoder (OpenCV), which also gives
// the error messages: this path only ever returns complete, checked pixels or nothing.
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

namespace rgbdslam::png {

struct Pixels {
  int width = 0, height = 0;
  int channels = 0;   ///< 1 grey, 3 RGB, 4 RGBA
  int bit_depth = 0;  ///< 8 or 16 (16: grey only, samples big-endian as in the file)
  std::size_t row_bytes = 0;  ///< width * channels * bit_depth / 8
  unsigned filters_seen = 0;  ///< bit f set when a row used filter type f (0 None .. 4 Paeth)
  /// Row v's row_bytes unfiltered bytes. The rows stay where the inflate put them (each after its filter byte),
  /// instead of being packed by another pass over the image.
  const std::uint8_t* row(int v) const { return data + std::size_t(v) * (row_bytes + 1) + 1; }
  /// height rows of 1 + row_bytes, in the calling thread's decoding buffer: valid until its next decode(). The
  /// buffer is kept from image to image, as are the stream's: a fresh 1 MB allocation per image was page faults
  /// (~3 ms of a 640x480 colour image's 5 on this project's virtual machines, bench_io) where malloc maps it anew.
  const std::uint8_t* data = nullptr;
};

/// The zlib inflaters a build has: libdeflate always, ISA-L where libisal-dev was found. kFastest picks ISA-L
/// when present. The results are the same bytes (each checks the stream's Adler-32); tests decode with each.
enum class Inflater { kFastest, kLibdeflate, kIsal };
std::vector<Inflater> inflaters();
const char* inflaterName(Inflater inflater);

/// The pixels of `file` (a whole PNG), or nothing when the file is not of a layout above or is not valid: a
/// chunk's CRC, the zlib stream (its Adler-32 too), its exact size, every filter byte, and IEND are checked.
/// Palette images and images with a tRNS chunk (which the general decoder expands to other layouts) go there.
std::optional<Pixels> decode(std::string_view file, std::uint64_t max_pixels, Inflater inflater = Inflater::kFastest);

}  // namespace rgbdslam::png
