#pragma once
// One exception type for every user-facing failure: the message names the file and the problem.
#include <fmt/format.h>

#include <stdexcept>
#include <string>
#include <utility>

namespace rgbdslam {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

template <class... Args>
[[noreturn]] void fail(fmt::format_string<Args...> format, Args&&... args) {
  throw Error(fmt::format(format, std::forward<Args>(args)...));
}

}  // namespace rgbdslam
