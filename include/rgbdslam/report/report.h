#pragma once
// OUT/report.html: one offline HTML page per run (or several runs side by side) with the summary, the plots,
// per-stage timing, the back-end's sub-maps and loops, and an interactive three.js 3-D view of the mesh and
// trajectories. three.js (npm package `three`, installed by scripts/setup.sh) is inlined into the page, so it
// opens by double click with no network. See docs/report.md.
#include <cstddef>
#include <string>
#include <vector>

#include "rgbdslam/io/ply.h"

namespace rgbdslam {

struct ReportOptions {
  std::vector<std::string> runs;  ///< run folders (each with run.json); one = a run's report, more = comparison
  std::string out;                ///< the HTML file to write
  /// The npm package folder of three.js (the one with build/three.module.js); empty = threeJsDir("").
  std::string three_dir;
  std::size_t max_triangles = 250000;  ///< mesh budget of the page, over all runs (vertex clustering beyond it)
};

struct ReportResult {
  std::string path;
  std::size_t bytes = 0;
  std::vector<std::string> notes;  ///< what the page lacks and why (no ground truth, no mesh, ...)
};

/// Writes the page atomically. Throws Error naming the file for a run folder without a readable run.json, an
/// unreadable trajectory/mesh/graph, or three.js not found (threeJsDir).
ReportResult writeReport(const ReportOptions& options);

/// Where three.js is: `override` if not empty, else $RGBDSLAM_THREE_DIR, else the path configured by CMake
/// (third_party/node_modules/three of the source tree). Throws Error saying how to install it (scripts/setup.sh)
/// when build/three.module.js, build/three.core.js or examples/jsm/controls/OrbitControls.js is missing.
std::string threeJsDir(const std::string& override_dir = "");

/// Vertex clustering (Rossignac & Borrel 1993): vertices snapped to a cubic grid are merged (mean position and
/// colour), triangles that collapse or repeat are dropped. The cell starts at the mesh's median edge length and
/// grows by 1.25x until at most max_triangles remain. A mesh already within budget is returned unchanged.
TriangleMesh decimateMesh(const TriangleMesh& mesh, std::size_t max_triangles);
/// One clustering pass with a given cell size (what decimateMesh iterates).
TriangleMesh clusterVertices(const TriangleMesh& mesh, float cell);

}  // namespace rgbdslam
