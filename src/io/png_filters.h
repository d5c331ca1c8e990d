#pragma once
// PNG row filters on plain data (PNG spec. Sect. 9.2), for the fast reader (png_inflate.cpp): the Sub filter's
// vector form next to its scalar twin.
#include <cstddef>
#include <cstdint>
#include <string>

namespace rgbdslam::png_filters {

/// Undoes the Sub filter in place: each byte plus the unfiltered byte `bpp` before it (0 for the first pixel).
/// n is a whole number of pixels of bpp = 1..4 bytes.
inline void unfilterSubScalar(std::uint8_t* row, std::size_t n, std::size_t bpp) {
  for (std::size_t i = bpp; i < n; ++i) row[i] = std::uint8_t(row[i] + row[i - bpp]);
}

/// The same, 16 bytes at a time as prefix sums per channel (dispatched; the scalar one under RGBDSLAM_SIMD=scalar).
void unfilterSub(std::uint8_t* row, std::size_t n, std::size_t bpp);

std::string target();

}  // namespace rgbdslam::png_filters
