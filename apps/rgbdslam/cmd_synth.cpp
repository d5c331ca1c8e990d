// `rgbdslam synth`: writes a synthetic RGB-D sequence with exact ground truth in the TUM layout.
#include <fmt/format.h>

#include <memory>
#include <string>

#include "commands.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/synth/generator.h"

namespace rgbdslam::app {
namespace {

struct SynthArgs {
  synth::SynthOptions options;
  long long seed = 0;  ///< read signed so that a negative seed is an error instead of wrapping
  std::string out;
  bool list = false;
};

void listNames() {
  fmt::print("scenes:\n");
  for (const auto& name : synth::sceneNames()) fmt::print("  {:<14} {}\n", name, synth::describeScene(name));
  fmt::print("trajectories:\n");
  for (const auto& name : synth::trajectoryNames()) fmt::print("  {:<14} {}\n", name, synth::describeTrajectory(name));
  fmt::print("noise:\n  {:<14} exact depth and clean colour\n  {:<14} {}\n", "none", "kinect",
             "Kinect v1 model: disparity quantisation, Nguyen et al. 2012 axial noise, dropouts, colour noise");
}

void runSynth(SynthArgs args) {
  if (args.list) {
    listNames();
    return;
  }
  if (args.seed < 0) fail("synth: --seed must be >= 0, got {}", args.seed);
  if (args.out.empty()) fail("synth: --out DIR is required (or --list to see the scenes and trajectories)");
  synth::SynthOptions o = args.options;
  o.seed = static_cast<std::uint64_t>(args.seed);
  const Timer timer;
  synth::writeSequence(o, args.out);
  fmt::print("wrote {} frames of scene '{}' (trajectory {}, seed {}, noise {}, {} fps) to {} in {:.1f} s\n", o.frames,
             o.scene, o.trajectory, o.seed, o.noise, o.fps, args.out, timer.elapsedMs() / 1000.0);
}

}  // namespace

void registerSynthCommand(CLI::App& root) {
  auto args = std::make_shared<SynthArgs>();
  CLI::App* cmd = root.add_subcommand(
      "synth", "write a synthetic RGB-D sequence (TUM layout) with exact ground truth: rgb/, depth/, rgb.txt, "
               "depth.txt, associations.txt, groundtruth.txt, camera.yaml");
  cmd->add_option("--scene", args->options.scene, "room | poster | corridor | room-mover")->capture_default_str();
  cmd->add_option("--trajectory", args->options.trajectory, "handheld | fast-rotation | loop")->capture_default_str();
  cmd->add_option("--frames", args->options.frames, "number of frames")->capture_default_str();
  cmd->add_option("--out", args->out, "output folder (created)");
  cmd->add_option("--seed", args->seed, "seed for textures, motion and noise")->capture_default_str();
  cmd->add_option("--noise", args->options.noise, "none | kinect")->capture_default_str();
  cmd->add_option("--fps", args->options.fps, "frame rate; frame k is stamped 1.0 + k / fps")->capture_default_str();
  cmd->add_flag("--list", args->list, "list the scenes, trajectories and noise models");
  cmd->callback([args] { runSynth(*args); });
}

}  // namespace rgbdslam::app
