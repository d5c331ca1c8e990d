#pragma once
// The configuration of `rgbdslam run`: one key table per options struct (src/pipeline/config.cpp) serves
// run.json, --print-config, YAML files and JSON; docs/configuration.md documents every key.
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/synth/generator.h"

namespace rgbdslam {

/// Upper bound of synthetic.frames (that of `synth --frames`).
inline constexpr int kMaxSyntheticFrames = synth::kMaxFrames;

/// Every range check of every option (each module's validate() and the checks of the structs without one).
/// Throws Error naming the key and the value. applyYamlConfig and configFromJson call it; so must every other
/// path that builds RunOptions (command-line flags, tests, the Slam facade).
void validate(const RunOptions& options);

/// JSON (as configToJson writes it, every key present) -> options, then validate().
void configFromJson(const nlohmann::json& j, RunOptions& options);

/// Every configuration key, dotted (tracker.icp.max_distance), in the order of configToJson.
std::vector<std::string> configKeys();

}  // namespace rgbdslam
