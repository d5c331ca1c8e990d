#pragma once
// Which FrameSource `rgbdslam run --dataset SPEC` reads: a TUM-layout folder, or "synthetic[:scene[:trajectory]]"
// rendered on the fly (or written to OUT/dataset first with synthetic_write). New kinds of source (bags, live
// sensors) are dispatched here, so the pipeline and the facade never name a concrete source.
#include <memory>
#include <nlohmann/json.hpp>

#include "rgbdslam/io/frame_source.h"

namespace rgbdslam {

struct RunOptions;

/// Opens options.dataset; fills report["synthetic"] for a synthetic spec. Throws Error naming what is wrong.
std::unique_ptr<FrameSource> openFrameSource(const RunOptions& options, nlohmann::json& report);

}  // namespace rgbdslam
