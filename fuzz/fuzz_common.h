#pragma once
// libFuzzer helpers: the parsers read files, so each input is written to a per-process file in /dev/shm
// (or /tmp) first. A parser may throw rgbdslam::Error (bad input, the expected outcome); anything else --
// another exception, a crash, a leak, a sanitizer report -- is a finding.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <string>

#include "rgbdslam/core/error.h"

namespace rgbdslam::fuzz {

inline std::string inputPath(const char* suffix) {
  static const std::string dir = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
  return dir + "/rgbdslam-fuzz-" + std::to_string(getpid()) + suffix;
}

inline std::string writeInput(const std::uint8_t* data, std::size_t size, const char* suffix) {
  const std::string path = inputPath(suffix);
  std::ofstream(path, std::ios::binary | std::ios::trunc).write(reinterpret_cast<const char*>(data), std::streamsize(size));
  return path;
}

/// Runs f; Error is fine, any other exception aborts (libFuzzer reports it with the input).
template <class F>
void expectOnlyErrors(F&& f) {
  try {
    f();
  } catch (const rgbdslam::Error&) {
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unexpected exception (not rgbdslam::Error): %s\n", e.what());
    std::abort();
  }
}

}  // namespace rgbdslam::fuzz
