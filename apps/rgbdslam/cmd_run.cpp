// Placeholder until the 'run' command lands; replaced by its implementation.
#include "commands.h"
#include "rgbdslam/core/error.h"

namespace rgbdslam::app {
void registerRunCommand(CLI::App& root) {
  root.add_subcommand("run", "(not built yet)")->callback([] { fail("'run' is not implemented yet"); });
}
}  // namespace rgbdslam::app
