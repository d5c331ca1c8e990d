#include "jpeg_turbo.h"

#include <turbojpeg.h>

#include <memory>

namespace rgbdslam::jpeg {
namespace {

struct HandleDeleter {
  void operator()(void* handle) const { tjDestroy(handle); }
};

/// A fresh decompressor for each call (~10 us against ~1 ms of decoding): a handle kept from image to image
/// carried a failed image's state into the next header read, which then found no size (fuzz_image, a run of
/// damaged files), so the size check before decoding was skipped.
using Handle = std::unique_ptr<void, HandleDeleter>;
Handle newHandle() { return Handle(tjInitDecompress()); }

// TurboJPEG takes an unsigned long size and a non-const buffer (it does not write to it).
bool fits(std::string_view file) { return !file.empty() && file.size() <= std::size_t(~0ul); }
unsigned char* bytes(std::string_view file) {
  return const_cast<unsigned char*>(reinterpret_cast<const unsigned char*>(file.data()));
}

}  // namespace

std::optional<Header> readHeader(std::string_view file) {
  const Handle owner = newHandle();
  tjhandle handle = owner.get();
  if (!handle || !fits(file)) return std::nullopt;
  int width = 0, height = 0, subsampling = 0, colour_space = -1;
  const bool ok = tjDecompressHeader3(handle, bytes(file), static_cast<unsigned long>(file.size()), &width, &height,
                                      &subsampling, &colour_space) == 0;
  // A warning (stray bytes between markers) fails the call after the header was read: the size stands.
  if (!ok && tjGetErrorCode(handle) != TJERR_WARNING) return std::nullopt;
  if (width <= 0 || height <= 0) return std::nullopt;
  const bool rgb = colour_space != TJCS_CMYK && colour_space != TJCS_YCCK;  // no RGB output for these
  return Header{width, height, ok && rgb};
}

bool decodeRgb(std::string_view file, const Header& header, std::uint8_t* rgb) {
  const Handle owner = newHandle();
  tjhandle handle = owner.get();
  if (!handle || !fits(file)) return false;
  // The library's defaults, as OpenCV's decoder leaves them (accurate integer IDCT, smooth upsampling); a warning
  // (e.g. a corrupt or truncated segment) ends the decoding as an error, for the general decoder to judge.
  return tjDecompress2(handle, bytes(file), static_cast<unsigned long>(file.size()), rgb, header.width,
                       header.width * 3, header.height, TJPF_RGB, TJFLAG_STOPONWARNING) == 0;
}

}  // namespace rgbdslam::jpeg
