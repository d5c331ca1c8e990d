// rgbdslam: RGB-D camera tracking and dense reconstruction. See README.md for the subcommands.
#include <malloc.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <exception>

#include "commands.h"
#include "rgbdslam/core/error.h"

int main(int argc, char** argv) {
  // Per-frame images (1-5 MB each) would otherwise be mmap'ed and unmapped on every allocation, and each
  // first touch of a fresh page costs a page fault (measured: up to a third of the preprocessing time on a
  // VM). Serving them from the heap and keeping freed memory there lets the next frame reuse the pages.
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  CLI::App app{"rgbdslam " RGBDSLAM_VERSION ": RGB-D odometry, SLAM and evaluation"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("rgbdslam ") + RGBDSLAM_VERSION);
  rgbdslam::app::registerRunCommand(app);
  rgbdslam::app::registerEvalCommand(app);
  rgbdslam::app::registerSynthCommand(app);
  rgbdslam::app::registerBenchCommand(app);
  rgbdslam::app::registerReportCommand(app);
  rgbdslam::app::registerConvertCommand(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const rgbdslam::Error& e) {
    spdlog::error("{}", e.what());
    return 2;
  } catch (const std::exception& e) {
    spdlog::error("unexpected failure: {}", e.what());
    return 3;
  }
  return 0;
}
