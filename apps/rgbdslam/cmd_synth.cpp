// Placeholder until the 'synth' command lands; replaced by its implementation.
#include "commands.h"
#include "rgbdslam/core/error.h"

namespace rgbdslam::app {
void registerSynthCommand(CLI::App& root) {
  root.add_subcommand("synth", "(not built yet)")->callback([] { fail("'synth' is not implemented yet"); });
}
}  // namespace rgbdslam::app
