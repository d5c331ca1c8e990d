#pragma once
// Image files <-> rgbdslam images, through OpenCV's codecs. Every failure is an Error naming the file.
#include <cstdint>
#include <string>
#include <string_view>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/image.h"
#include "rgbdslam/io/file_io.h"

namespace rgbdslam {

/// Bounds of what the readers accept (a bigger header or file is an Error before anything is allocated).
inline constexpr std::uint32_t kMaxImageSide = 16384;
inline constexpr std::uint64_t kMaxImagePixels = std::uint64_t(64) << 20;  ///< 64 Mpixel
inline constexpr std::uint64_t kMaxImageFileBytes = std::uint64_t(512) << 20;

/// Reads a 16-bit single-channel PNG and converts to metres (invalid raw values -> 0).
/// Errors: missing file, undecodable/truncated file, not 16-bit, not single-channel.
DepthImage readDepth(const std::string& path, const DepthEncoding& encoding);
/// Reads an 8-bit colour image (PNG/JPEG; grey is expanded to RGB, alpha dropped). Errors as above.
ColourImage readColour(const std::string& path);
/// The zlib inflater of the PNG readers' fast path in this build: "isa-l" or "libdeflate" (run.json versions).
const char* pngInflater();
/// Writes depth as 16-bit PNG: round(metres * scale), 0 for invalid or out-of-range.
void writeDepth(const std::string& path, const DepthImage& depth, double scale);
void writeColour(const std::string& path, const ColourImage& colour);


}  // namespace rgbdslam
