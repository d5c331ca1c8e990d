// Placeholder until the 'eval' command lands; replaced by its implementation.
#include "commands.h"
#include "rgbdslam/core/error.h"

namespace rgbdslam::app {
void registerEvalCommand(CLI::App& root) {
  root.add_subcommand("eval", "(not built yet)")->callback([] { fail("'eval' is not implemented yet"); });
}
}  // namespace rgbdslam::app
