#pragma once
// Shared helpers for the test suite.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>
#include <system_error>

#include "rgbdslam/core/error.h"

namespace rgbdslam::test {

/// Path of a folder in ../shared/data, or empty when it is not there.
inline std::string dataPath(const std::string& name) {
  const std::filesystem::path p = std::filesystem::path(RGBDSLAM_DATA_DIR) / name;
  return std::filesystem::exists(p) ? p.string() : std::string();
}

/// This test process's folder under $TMPDIR/rgbdslam_tests: named by the process id, so that two runs of the suite
/// at once (two build trees, a CI clone beside a developer's tests) never share a test's files. Removed when the
/// process exits, unless RGBDSLAM_KEEP_TEST_FILES is set (to look at a failed test's outputs).
inline const std::filesystem::path& processTempRoot() {
  struct Root {
    std::filesystem::path path =
        std::filesystem::temp_directory_path() / "rgbdslam_tests" / ("pid" + std::to_string(::getpid()));
    ~Root() {
      if (std::getenv("RGBDSLAM_KEEP_TEST_FILES")) return;
      std::error_code ignored;
      std::filesystem::remove_all(path, ignored);
    }
  };
  static const Root root;
  return root.path;
}

/// A fresh, empty temporary folder unique to the running test (and process).
inline std::filesystem::path tempDir(const std::string& tag = "") {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = std::string(info->test_suite_name()) + "_" + info->name() + tag;
  for (auto& c : name)
    if (c == '/') c = '_';
  const auto dir = processTempRoot() / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

/// The message of the rgbdslam::Error that f() throws; a test failure (and "") when it throws none.
template <class F>
std::string errorOf(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected an rgbdslam::Error";
  return {};
}

}  // namespace rgbdslam::test

/// Skips the test with a reason when a data folder is absent.
#define RGBDSLAM_REQUIRE_DATA(var, name)                                                      \
  const std::string var = ::rgbdslam::test::dataPath(name);                                 \
  if (var.empty()) GTEST_SKIP() << "dataset " << name << " not found under " RGBDSLAM_DATA_DIR
