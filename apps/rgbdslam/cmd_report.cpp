// `rgbdslam report`: rebuild OUT/report.html from a run's outputs, or compare several runs on one page.
#include <spdlog/spdlog.h>

#include <filesystem>
#include <iostream>
#include <memory>

#include "commands.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/report/report.h"

namespace rgbdslam::app {

void registerReportCommand(CLI::App& root) {
  struct Args {
    std::vector<std::string> runs;
    std::string out, three_dir;
    std::size_t max_triangles = ReportOptions{}.max_triangles;
  };
  auto args = std::make_shared<Args>();
  CLI::App* cmd = root.add_subcommand(
      "report", "Write the offline HTML report (3-D view, plots, timing) of a run folder, or compare several runs");
  cmd->add_option("runs", args->runs, "Run output folders (with run.json); two or more are compared side by side")
      ->required();
  cmd->add_option("--out", args->out, "HTML file (default: RUN/report.html for one run, compare.html for several)");
  cmd->add_option("--three-dir", args->three_dir,
                  "npm package folder of three.js (default: $RGBDSLAM_THREE_DIR, else the one scripts/setup.sh installs)");
  cmd->add_option("--max-triangles", args->max_triangles, "Mesh budget of the page over all runs (decimated beyond)");
  cmd->callback([args] {
    ReportOptions options;
    options.runs = args->runs;
    options.three_dir = args->three_dir;
    options.max_triangles = args->max_triangles;
    options.out = !args->out.empty()        ? args->out
                  : args->runs.size() == 1 ? (std::filesystem::path(args->runs[0]) / "report.html").string()
                                           : std::string("compare.html");
    const ReportResult r = writeReport(options);
    for (const auto& n : r.notes) spdlog::info("report: {}", n);
    std::cout << "report " << r.path << " (" << fmt::format("{:.1f}", r.bytes / 1048576.0) << " MiB)\n";
  });
}

}  // namespace rgbdslam::app
