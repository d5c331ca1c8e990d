#pragma once
// Each subcommand registers itself on the root CLI11 app; its callback throws rgbdslam::Error on bad input.
#include <CLI/CLI.hpp>

namespace rgbdslam::app {

void registerRunCommand(CLI::App& root);
void registerEvalCommand(CLI::App& root);
void registerSynthCommand(CLI::App& root);
void registerBenchCommand(CLI::App& root);
void registerReportCommand(CLI::App& root);
void registerConvertCommand(CLI::App& root);  ///< `convert`: folder <-> bag, fakenect dumps
void registerBenchGridCommand(CLI::App& bench);  ///< `bench grid`, called from registerBenchCommand

}  // namespace rgbdslam::app
