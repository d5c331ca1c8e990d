#include "png_inflate.h"
#include "png_filters.h"

#include <libdeflate.h>
#if defined(RGBDSLAM_HAVE_ISAL)
#include <isa-l/igzip_lib.h>
#endif

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <memory>

namespace rgbdslam::png {
namespace {

/// A per-thread buffer kept from a much larger image than the one in hand (over 4x what it needs plus `slack`)
/// is given back first: one huge image must not pin its memory for the rest of the sequence.
void releaseIfOversized(std::vector<std::uint8_t>& buffer, std::size_t needed, std::size_t slack) {
  if (buffer.capacity() > 4 * needed + slack) std::vector<std::uint8_t>().swap(buffer);
}

std::uint32_t be32(const unsigned char* p) {
  return std::uint32_t(p[0]) << 24 | std::uint32_t(p[1]) << 16 | std::uint32_t(p[2]) << 8 | std::uint32_t(p[3]);
}

struct DecompressorDeleter {
  void operator()(libdeflate_decompressor* d) const { libdeflate_free_decompressor(d); }
};

/// One decompressor per thread (its state is a few KiB, allocated once).
libdeflate_decompressor* threadDecompressor() {
  static thread_local std::unique_ptr<libdeflate_decompressor, DecompressorDeleter> d(libdeflate_alloc_decompressor());
  return d.get();
}

/// The zlib stream `in` inflated into exactly `size` bytes at `out`; false for anything else (a damaged stream or
/// Adler-32, a stream that ends early or late, a preset dictionary).
bool inflateZlib(Inflater inflater, const std::vector<std::uint8_t>& in, std::uint8_t* out, std::size_t size) {
#if defined(RGBDSLAM_HAVE_ISAL)
  if (inflater != Inflater::kLibdeflate) {
    // The state holds ISA-L's decoding tables (~20 KiB): one per thread, reinitialised per stream.
    static thread_local std::unique_ptr<inflate_state> state = std::make_unique<inflate_state>();
    if (in.size() > UINT32_MAX || size > UINT32_MAX) return false;  // avail_in / avail_out are 32-bit
    isal_inflate_init(state.get());
    state->next_in = const_cast<std::uint8_t*>(in.data());
    state->avail_in = std::uint32_t(in.size());
    state->next_out = out;
    state->avail_out = std::uint32_t(size);
    state->crc_flag = ISAL_ZLIB;  // the zlib header is parsed and the Adler-32 checked
    return isal_inflate_stateless(state.get()) == ISAL_DECOMP_OK && state->total_out == size;
  }
#else
  (void)inflater;
#endif
  std::size_t got = 0;
  return libdeflate_zlib_decompress(threadDecompressor(), in.data(), in.size(), out, size, &got) ==
             LIBDEFLATE_SUCCESS &&
         got == size;
}

/// PNG spec. Sect. 9.4 with p = a + b - c: pa = |b - c|, pb = |a - c|, pc = |a + b - 2c|; the nearest of a, b, c
/// with ties to a, then b. Written as selects on min(pb, pc), which compile to conditional moves: the row's
/// chain through `a` then waits on no mispredicted branch (7-Scenes depth rows are mostly Paeth).
int paeth(int a, int b, int c) {
  const int pa = std::abs(b - c), pb = std::abs(a - c), pc = std::abs(a + b - 2 * c);
  const int b_or_c = pb <= pc ? b : c;
  return pa <= std::min(pb, pc) ? a : b_or_c;
}

/// Average and Paeth (PNG spec. Sect. 9.2) for a pixel of kBpp bytes: each byte depends on the one a pixel
/// before it, which the loop keeps in registers (a, and c for Paeth) instead of reading it back from the row it
/// just stored, so its chains run at an add per byte and channel. n is a whole number of pixels. (Sub, a prefix
/// sum per channel, is png_filters.h's vector kernel.)
template <int kType, std::size_t kBpp>
void unfilterPixels(std::uint8_t* row, const std::uint8_t* prev, std::size_t n) {
  int a[kBpp], c[kBpp];
#pragma GCC unroll 4
  for (std::size_t k = 0; k < kBpp; ++k) {  // the first pixel: a = c = 0
    if constexpr (kType == 3) row[k] = std::uint8_t(row[k] + (prev[k] >> 1));
    if constexpr (kType == 4) row[k] = std::uint8_t(row[k] + prev[k]);
    a[k] = row[k], c[k] = prev[k];
  }
  for (std::size_t i = kBpp; i < n; i += kBpp) {
#pragma GCC unroll 4
    for (std::size_t k = 0; k < kBpp; ++k) {
      const int b = prev[i + k];
      int predicted;
      if constexpr (kType == 3) predicted = (a[k] + b) >> 1;
      else predicted = paeth(a[k], b, c[k]);
      const std::uint8_t x = std::uint8_t(row[i + k] + predicted);
      row[i + k] = x;
      a[k] = x, c[k] = b;
    }
  }
}

template <int kType>
bool unfilterPixels(std::uint8_t* row, const std::uint8_t* prev, std::size_t n, std::size_t bpp) {
  if (n % bpp != 0) return false;
  switch (bpp) {
    case 1: unfilterPixels<kType, 1>(row, prev, n); return true;
    case 2: unfilterPixels<kType, 2>(row, prev, n); return true;
    case 3: unfilterPixels<kType, 3>(row, prev, n); return true;
    case 4: unfilterPixels<kType, 4>(row, prev, n); return true;
    default: return false;
  }
}

/// PNG spec. Sect. 9.2: undoes row filter `type` in place; `prev` is the unfiltered row above (zeros for the
/// first row), bpp the bytes per complete pixel (1, 2, 3 or 4: the layouts decode() takes).
bool unfilterRow(int type, std::uint8_t* row, const std::uint8_t* prev, std::size_t n, std::size_t bpp) {
  switch (type) {
    case 0: return true;
    case 2:
      for (std::size_t i = 0; i < n; ++i) row[i] = std::uint8_t(row[i] + prev[i]);
      return true;
    case 1:  // every row of TUM's colour and depth PNGs
      if (n % bpp != 0 || bpp > 4) return false;
      png_filters::unfilterSub(row, n, bpp);
      return true;
    case 3: return unfilterPixels<3>(row, prev, n, bpp);
    case 4: return unfilterPixels<4>(row, prev, n, bpp);
    default: return false;
  }
}

}  // namespace

std::vector<Inflater> inflaters() {
#if defined(RGBDSLAM_HAVE_ISAL)
  return {Inflater::kLibdeflate, Inflater::kIsal};
#else
  return {Inflater::kLibdeflate};
#endif
}

const char* inflaterName(Inflater inflater) {
  switch (inflater) {
    case Inflater::kLibdeflate: return "libdeflate";
    case Inflater::kIsal: return "isa-l";
    case Inflater::kFastest: break;
  }
#if defined(RGBDSLAM_HAVE_ISAL)
  return "isa-l";
#else
  return "libdeflate";
#endif
}

std::optional<Pixels> decode(std::string_view file, std::uint64_t max_pixels, Inflater inflater) {
#if !defined(RGBDSLAM_HAVE_ISAL)
  if (inflater == Inflater::kIsal) return std::nullopt;  // not in this build
#endif
  static constexpr std::string_view kSignature("\x89PNG\r\n\x1a\n", 8);
  if (file.size() < 8 + 25 || file.substr(0, 8) != kSignature) return std::nullopt;
  const auto* b = reinterpret_cast<const unsigned char*>(file.data());
  const std::size_t size = file.size();
  Pixels out;
  int colour_type = -1;
  // The thread's buffers (see Pixels::data): their capacity stays, so a sequence's images reuse the same pages.
  static thread_local std::vector<std::uint8_t> idat, filtered;
  releaseIfOversized(idat, file.size(), std::size_t(16) << 20);
  idat.clear();
  bool ended = false, idat_ended = false;
  for (std::size_t i = 8; i < size;) {
    if (size - i < 12) return std::nullopt;
    const std::uint32_t length = be32(b + i);
    if (length > size - i - 12) return std::nullopt;
    const unsigned char* type = b + i + 4;
    const unsigned char* data = b + i + 8;
    if (libdeflate_crc32(0, type, length + 4) != be32(data + length)) return std::nullopt;
    const bool first = i == 8;
    i += 12 + std::size_t(length);
    if (first != (std::memcmp(type, "IHDR", 4) == 0)) return std::nullopt;  // IHDR first, and only there
    if (first) {
      if (length != 13) return std::nullopt;
      const std::uint32_t w = be32(data), h = be32(data + 4);
      out.bit_depth = data[8], colour_type = data[9];
      if (data[10] != 0 || data[11] != 0 || data[12] != 0) return std::nullopt;  // deflate, adaptive, no interlace
      if (w == 0 || h == 0 || w > (1u << 20) || h > (1u << 20) || std::uint64_t(w) * h > max_pixels) return std::nullopt;
      out.width = int(w), out.height = int(h);
      if (out.bit_depth == 8 && (colour_type == 0 || colour_type == 2 || colour_type == 6))
        out.channels = colour_type == 0 ? 1 : colour_type == 2 ? 3 : 4;
      else if (out.bit_depth == 16 && colour_type == 0)
        out.channels = 1;
      else
        return std::nullopt;
    } else if (std::memcmp(type, "IDAT", 4) == 0) {
      if (idat_ended) return std::nullopt;  // the IDAT chunks must be consecutive (PNG spec. Sect. 5.6)
      idat.insert(idat.end(), data, data + length);
      continue;
    } else if (std::memcmp(type, "IEND", 4) == 0) {
      ended = true;
      break;
    } else if (std::memcmp(type, "PLTE", 4) == 0 || std::memcmp(type, "tRNS", 4) == 0 || !(type[0] & 0x20)) {
      return std::nullopt;  // a palette, transparency, or an unknown critical chunk: the general decoder's
    }
    idat_ended = !idat.empty();
  }
  if (!ended || idat.empty()) return std::nullopt;
  const std::size_t bpp = std::size_t(out.channels) * out.bit_depth / 8;
  const std::size_t row_bytes = std::size_t(out.width) * bpp;
  out.row_bytes = row_bytes;
  const std::size_t filtered_bytes = (row_bytes + 1) * std::size_t(out.height);
  releaseIfOversized(filtered, filtered_bytes, std::size_t(16) << 20);
  if (filtered.size() < filtered_bytes) filtered.resize(filtered_bytes);  // zero-filled only where it grows
  if (!inflateZlib(inflater, idat, filtered.data(), filtered_bytes)) return std::nullopt;  // writes every byte
  out.data = filtered.data();
  // Rows are unfiltered in place, each after its filter byte; the first against a row of zeros (kept too).
  static thread_local std::vector<std::uint8_t> zeros;
  releaseIfOversized(zeros, row_bytes, std::size_t(1) << 20);
  if (zeros.size() < row_bytes) zeros.assign(row_bytes, 0);
  for (int v = 0; v < out.height; ++v) {
    std::uint8_t* src = filtered.data() + std::size_t(v) * (row_bytes + 1);
    const std::uint8_t* prev = v > 0 ? src - row_bytes : zeros.data();
    if (!unfilterRow(src[0], src + 1, prev, row_bytes, bpp)) return std::nullopt;
    out.filters_seen |= 1u << src[0];
  }
  return out;
}

}  // namespace rgbdslam::png
