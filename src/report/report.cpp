// The offline HTML report of one or several runs (docs/report.md). Everything the page needs is inlined: the
// run data as JSON (mesh arrays base64-encoded), the SVG plots of src/eval/svg_plot.cpp, and three.js from its
// npm package as data: URLs behind an import map, so the page loads nothing from the network.
#include "rgbdslam/report/report.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <regex>
#include <unordered_map>

#include "rgbdslam/backend/pose_graph.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/eval/metrics.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/io/trajectory.h"
#include "report_assets.h"

#ifndef RGBDSLAM_THREE_DIR
#define RGBDSLAM_THREE_DIR ""
#endif

namespace fs = std::filesystem;

namespace rgbdslam {
namespace {

std::string base64(const void* data, std::size_t n) {
  static constexpr char kTable[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  const auto* p = static_cast<const unsigned char*>(data);
  std::string out;
  out.reserve((n + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < n; i += 3) {
    const std::uint32_t v = (std::uint32_t(p[i]) << 16) | (std::uint32_t(p[i + 1]) << 8) | p[i + 2];
    out += kTable[(v >> 18) & 63], out += kTable[(v >> 12) & 63], out += kTable[(v >> 6) & 63], out += kTable[v & 63];
  }
  if (i + 1 == n) {
    const std::uint32_t v = std::uint32_t(p[i]) << 16;
    out += kTable[(v >> 18) & 63], out += kTable[(v >> 12) & 63], out += "==";
  } else if (i + 2 == n) {
    const std::uint32_t v = (std::uint32_t(p[i]) << 16) | (std::uint32_t(p[i + 1]) << 8);
    out += kTable[(v >> 18) & 63], out += kTable[(v >> 12) & 63], out += kTable[(v >> 6) & 63], out += '=';
  }
  return out;
}

/// JSON that may sit inside <script>: "</" cannot end the element when written "<\/" (same JSON string).
std::string scriptSafeJson(const nlohmann::json& j) {
  const std::string s = j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  std::string out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '<' && i + 1 < s.size() && (s[i + 1] == '/' || s[i + 1] == '!')) {
      out += "\\u003c";
      continue;
    }
    out += s[i];
  }
  return out;
}

/// An SVG file as an inline <svg> element: the XML declaration and the namespace attribute (an identifier,
/// but a URL-looking one) go; HTML parses inline SVG without them.
std::string inlineSvg(std::string svg) {
  const auto start = svg.find("<svg");
  if (start == std::string::npos) return {};
  svg.erase(0, start);
  const std::string ns = " xmlns=\"http://www.w3.org/2000/svg\"";
  if (const auto p = svg.find(ns); p != std::string::npos) svg.erase(p, ns.size());
  return svg;
}

nlohmann::json positions(const Trajectory& t, const Eigen::Isometry3d& T = Eigen::Isometry3d::Identity()) {
  nlohmann::json stamps = nlohmann::json::array(), xyz = nlohmann::json::array();
  for (const auto& p : t) {
    const Eigen::Vector3d x = T * p.T_world_cam.translation();
    stamps.push_back(p.timestamp);
    for (int k = 0; k < 3; ++k) xyz.push_back(std::round(x[k] * 1e5) / 1e5);
  }
  return {{"t", stamps}, {"p", xyz}};
}

std::string readText(const fs::path& p) { return readFileBytes(p.string()); }

std::string tempPath(const std::string& stem) {
  static int counter = 0;
  return (fs::temp_directory_path() /
          fmt::format("rgbdslam_report_{}_{}_{}.svg", static_cast<long>(::getpid()), counter++, stem))
      .string();
}

/// The ground truth of a run: outputs.groundtruth of run.json, OUT/groundtruth.txt, or the dataset folder's.
std::optional<std::string> groundTruthPath(const fs::path& folder, const nlohmann::json& run) {
  std::vector<fs::path> candidates;
  if (run.contains("outputs") && run["outputs"].contains("groundtruth") && run["outputs"]["groundtruth"].is_string())
    candidates.emplace_back(run["outputs"]["groundtruth"].get<std::string>());
  candidates.push_back(folder / "groundtruth.txt");
  if (run.contains("dataset") && run["dataset"].contains("folder") && run["dataset"]["folder"].is_string())
    candidates.push_back(fs::path(run["dataset"]["folder"].get<std::string>()) / "groundtruth.txt");
  for (const auto& c : candidates) {
    std::error_code ec;
    if (fs::is_regular_file(c, ec)) return c.string();
  }
  return std::nullopt;
}

nlohmann::json meshJson(const TriangleMesh& mesh, std::size_t original_triangles) {
  std::vector<float> v;
  v.reserve(mesh.vertices.size() * 3);
  for (const auto& p : mesh.vertices) v.insert(v.end(), {p.x(), p.y(), p.z()});
  std::vector<std::uint8_t> c;
  if (mesh.colours.size() == mesh.vertices.size()) {
    c.reserve(mesh.colours.size() * 3);
    for (const auto& rgb : mesh.colours) c.insert(c.end(), {rgb.r, rgb.g, rgb.b});
  }
  std::vector<std::uint32_t> idx;
  idx.reserve(mesh.triangles.size() * 3);
  for (const auto& t : mesh.triangles)
    for (int k : t) idx.push_back(static_cast<std::uint32_t>(k));
  return {{"vertices", base64(v.data(), v.size() * sizeof(float))},
          {"colours", base64(c.data(), c.size())},
          {"indices", base64(idx.data(), idx.size() * sizeof(std::uint32_t))},
          {"vertex_count", mesh.vertices.size()},
          {"triangle_count", mesh.triangles.size()},
          {"original_triangle_count", original_triangles}};
}

nlohmann::json loadRun(const fs::path& folder, std::size_t max_triangles, std::vector<std::string>& notes) {
  const fs::path run_path = folder / "run.json";
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) fail("report: run folder {} does not exist", folder.string());
  if (!fs::is_regular_file(run_path, ec)) fail("report: {} not found (is {} a run's output folder?)", run_path.string(), folder.string());
  nlohmann::json run;
  try {
    run = nlohmann::json::parse(readText(run_path));
  } catch (const nlohmann::json::exception& e) {
    fail("report: {} is not valid JSON: {}", run_path.string(), e.what());
  }
  if (!run.is_object()) fail("report: {} does not hold a JSON object", run_path.string());

  std::string name = fs::absolute(folder).lexically_normal().filename().string();
  if (name.empty()) name = fs::absolute(folder).lexically_normal().parent_path().filename().string();
  nlohmann::json r = {{"name", name}, {"folder", fs::absolute(folder).lexically_normal().string()}, {"run", run}};
  nlohmann::json run_notes = nlohmann::json::array();
  auto note = [&](const std::string& s) {
    run_notes.push_back(s);
    notes.push_back(name + ": " + s);
  };

  Trajectory est;
  const fs::path traj_path = folder / "trajectory.txt";
  if (fs::is_regular_file(traj_path, ec)) {
    est = readTumTrajectory(traj_path.string());
    r["trajectory"] = positions(est);
  } else {
    note("no trajectory.txt");
  }
  if (const fs::path odo = folder / "odometry_trajectory.txt"; fs::is_regular_file(odo, ec))
    r["odometry"] = positions(readTumTrajectory(odo.string()));

  // Ground truth, shown in the estimate's (the map's) frame: p_est = T_gt_est^-1 p_gt (ATE's Horn alignment).
  if (const auto gt_path = groundTruthPath(folder, run); gt_path && est.size() >= 3) {
    try {
      const Trajectory gt = readTumTrajectory(*gt_path);
      const AteResult ate = computeAte(gt, est);
      r["groundtruth"] = positions(gt, ate.T_gt_est.inverse());
      r["groundtruth_path"] = *gt_path;
      RpeResult rpe;
      try {
        RpeOptions rpe_options;
        if (run.contains("rpe") && run["rpe"].contains("delta_s")) rpe_options.delta = run["rpe"]["delta_s"].get<double>();
        rpe = computeRpe(gt, est, rpe_options);
      } catch (const Error& e) {
        note(std::string("no RPE: ") + e.what());
      }
      r["evaluation"] = toJson(ate, rpe);
      const std::string traj_svg = tempPath("trajectory"), err_svg = tempPath("errors");
      writeTrajectoryPlotSvg(traj_svg, ate);  // src/eval/svg_plot.cpp, as `run` and `eval` write them
      writeErrorPlotSvg(err_svg, ate, rpe);
      r["plots"] = {{"trajectory", inlineSvg(readText(traj_svg))}, {"errors", inlineSvg(readText(err_svg))}};
      fs::remove(traj_svg, ec);
      fs::remove(err_svg, ec);
    } catch (const Error& e) {
      note(std::string("ground truth not evaluated: ") + e.what());
    }
  } else if (!gt_path) {
    note("no ground truth (neither run.json's outputs.groundtruth, OUT/groundtruth.txt nor the dataset's)");
  }

  if (const fs::path mesh_path = folder / "mesh.ply"; fs::is_regular_file(mesh_path, ec)) {
    const TriangleMesh mesh = readPlyMesh(mesh_path.string());
    const TriangleMesh small = decimateMesh(mesh, max_triangles);
    r["mesh"] = meshJson(small, mesh.triangles.size());
    if (small.triangles.size() < mesh.triangles.size())
      spdlog::info("report: {}: mesh decimated for the browser, {} -> {} triangles", name, mesh.triangles.size(),
                   small.triangles.size());
  } else {
    note("no mesh.ply");
  }

  if (const fs::path g2o = folder / "graph.g2o"; fs::is_regular_file(g2o, ec)) {
    const PoseGraph graph = readG2o(g2o.string());
    nlohmann::json nodes = nlohmann::json::array(), edges = nlohmann::json::array();
    for (const auto& T : graph.T_world_node) {
      nlohmann::json m = nlohmann::json::array();
      for (int c = 0; c < 4; ++c)  // column-major, as three.js Matrix4.fromArray
        for (int row = 0; row < 4; ++row) m.push_back(std::round(T.matrix()(row, c) * 1e6) / 1e6);
      nodes.push_back(m);
    }
    for (const auto& e : graph.edges)
      edges.push_back({{"from", e.from}, {"to", e.to}, {"loop", e.kind == EdgeKind::Loop}, {"active", e.active}});
    r["graph"] = {{"nodes", nodes}, {"edges", edges}};
  }
  if (!run.contains("timing") || !run["timing"].contains("per_frame"))
    note("run.json has no timing.per_frame: per-stage medians only");
  r["notes"] = run_notes;
  return r;
}

/// The import map of the page: three.js's module build and OrbitControls as data: URLs. three.module.js imports
/// its core as "./three.core.js", which cannot resolve against a data: URL; it is rewritten to the bare
/// specifier "three/core", which the import map resolves.
std::string importMap(const std::string& dir) {
  const fs::path root(dir);
  std::string core = readText(root / "build" / "three.core.js");
  std::string module = readText(root / "build" / "three.module.js");
  std::string orbit = readText(root / "examples" / "jsm" / "controls" / "OrbitControls.js");
  const std::regex core_import(R"((from\s*)(['"])\./three\.core\.js\2)");
  module = std::regex_replace(module, core_import, "$1$2three/core$2");
  if (module.find("./three.core.js") != std::string::npos || module.find("from './") != std::string::npos ||
      module.find("from \"./") != std::string::npos)
    fail("report: {} imports a relative module the report cannot inline (unknown three.js layout)",
         (root / "build" / "three.module.js").string());
  auto url = [](const std::string& js) { return "data:text/javascript;base64," + base64(js.data(), js.size()); };
  const nlohmann::json map = {{"imports",
                               {{"three/core", url(core)},
                                {"three", url(module)},
                                {"three/addons/controls/OrbitControls.js", url(orbit)}}}};
  return map.dump();
}

std::string threeVersion(const std::string& dir) {
  try {
    return nlohmann::json::parse(readText(fs::path(dir) / "package.json")).value("version", "?");
  } catch (const std::exception&) {
    return "?";
  }
}

void replaceAll(std::string& s, const std::string& from, const std::string& to) {
  std::size_t pos = 0;
  while ((pos = s.find(from, pos)) != std::string::npos) {
    s.replace(pos, from.size(), to);
    pos += to.size();
  }
}

std::string escapeHtml(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '&') out += "&amp;";
    else if (c == '<') out += "&lt;";
    else if (c == '>') out += "&gt;";
    else out += c;
  }
  return out;
}

}  // namespace

std::string threeJsDir(const std::string& override_dir) {
  std::string dir = override_dir;
  std::string from = "--three-dir";
  if (dir.empty()) {
    if (const char* env = std::getenv("RGBDSLAM_THREE_DIR"); env && *env) dir = env, from = "RGBDSLAM_THREE_DIR";
  }
  if (dir.empty()) dir = RGBDSLAM_THREE_DIR, from = "the build configuration (RGBDSLAM_THREE_DIR)";
  const char* required[] = {"build/three.module.js", "build/three.core.js", "examples/jsm/controls/OrbitControls.js"};
  for (const char* f : required) {
    std::error_code ec;
    if (dir.empty() || !fs::is_regular_file(fs::path(dir) / f, ec))
      fail("report: three.js not found: {} is missing (folder from {}); install it with scripts/setup.sh "
           "(npm ci in third_party/) or point RGBDSLAM_THREE_DIR at the npm package folder `three`",
           (fs::path(dir) / f).string(), from);
  }
  return dir;
}

TriangleMesh clusterVertices(const TriangleMesh& mesh, float cell) {
  if (!(cell > 0.0f)) fail("clusterVertices: cell size must be positive (got {})", cell);
  struct Acc {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Vector3d rgb = Eigen::Vector3d::Zero();
    int n = 0;
  };
  const bool coloured = mesh.colours.size() == mesh.vertices.size();
  std::unordered_map<std::uint64_t, int> cell_id;
  cell_id.reserve(mesh.vertices.size());
  std::vector<int> remap(mesh.vertices.size());
  std::vector<Acc> acc;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Eigen::Vector3f& p = mesh.vertices[i];
    // 21 bits per axis: cells indexed relative to an offset so that negative coordinates pack too.
    auto q = [cell](float x) { return static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(x / cell)) + (1 << 20)) & 0x1fffff; };
    const std::uint64_t key = (q(p.x()) << 42) | (q(p.y()) << 21) | q(p.z());
    auto [it, inserted] = cell_id.try_emplace(key, static_cast<int>(acc.size()));
    if (inserted) acc.emplace_back();
    Acc& a = acc[it->second];
    a.sum += p.cast<double>();
    if (coloured) a.rgb += Eigen::Vector3d(mesh.colours[i].r, mesh.colours[i].g, mesh.colours[i].b);
    ++a.n;
    remap[i] = it->second;
  }
  TriangleMesh out;
  out.vertices.reserve(acc.size());
  for (const Acc& a : acc) {
    out.vertices.push_back((a.sum / a.n).cast<float>());
    if (coloured) {
      const Eigen::Vector3d c = a.rgb / a.n;
      out.colours.push_back({static_cast<std::uint8_t>(std::lround(c.x())), static_cast<std::uint8_t>(std::lround(c.y())),
                             static_cast<std::uint8_t>(std::lround(c.z()))});
    }
  }
  // Drop collapsed triangles and repeats of the same oriented vertex triple (canonical start vertex, sort, unique).
  out.triangles.reserve(mesh.triangles.size());
  for (const auto& t : mesh.triangles) {
    std::array<int, 3> m{remap.at(t[0]), remap.at(t[1]), remap.at(t[2])};
    if (m[0] == m[1] || m[1] == m[2] || m[0] == m[2]) continue;
    std::rotate(m.begin(), std::min_element(m.begin(), m.end()), m.end());
    out.triangles.push_back(m);
  }
  std::sort(out.triangles.begin(), out.triangles.end());
  out.triangles.erase(std::unique(out.triangles.begin(), out.triangles.end()), out.triangles.end());
  // Vertices no triangle uses are dropped.
  std::vector<int> used(out.vertices.size(), -1);
  TriangleMesh compact;
  for (auto& t : out.triangles)
    for (int& k : t) {
      if (used[k] < 0) {
        used[k] = static_cast<int>(compact.vertices.size());
        compact.vertices.push_back(out.vertices[k]);
        if (coloured) compact.colours.push_back(out.colours[k]);
      }
      k = used[k];
    }
  compact.triangles = std::move(out.triangles);
  return compact;
}

TriangleMesh decimateMesh(const TriangleMesh& mesh, std::size_t max_triangles) {
  if (mesh.triangles.size() <= max_triangles) return mesh;
  if (max_triangles == 0) return {};
  std::vector<float> edges;
  edges.reserve(std::min<std::size_t>(mesh.triangles.size(), 100000));
  const std::size_t step = std::max<std::size_t>(1, mesh.triangles.size() / 100000);
  for (std::size_t i = 0; i < mesh.triangles.size(); i += step) {
    const auto& t = mesh.triangles[i];
    edges.push_back((mesh.vertices.at(t[0]) - mesh.vertices.at(t[1])).norm());
  }
  std::nth_element(edges.begin(), edges.begin() + edges.size() / 2, edges.end());
  // Triangle count falls roughly with the square of the cell: start near the expected size.
  float cell = std::max(edges[edges.size() / 2], 1e-6f) *
               static_cast<float>(std::sqrt(double(mesh.triangles.size()) / double(max_triangles)));
  for (int pass = 0; pass < 60; ++pass, cell *= 1.25f) {
    TriangleMesh out = clusterVertices(mesh, cell);
    if (out.triangles.size() <= max_triangles) return out;
  }
  fail("decimateMesh: could not bring {} triangles under {}", mesh.triangles.size(), max_triangles);
}

ReportResult writeReport(const ReportOptions& options) {
  if (options.runs.empty()) fail("report: no run folder given");
  if (options.out.empty()) fail("report: no output file given");
  const std::string three = threeJsDir(options.three_dir);
  ReportResult result;
  result.path = options.out;
  nlohmann::json runs = nlohmann::json::array();
  const std::size_t budget = std::max<std::size_t>(1000, options.max_triangles / options.runs.size());
  for (const auto& folder : options.runs) runs.push_back(loadRun(folder, budget, result.notes));
  const nlohmann::json data = {{"generator", "rgbdslam report"},
                               {"three_version", threeVersion(three)},
                               {"runs", runs}};
  std::string title = runs.size() == 1 ? "rgbdslam report: " + runs[0]["name"].get<std::string>()
                                       : fmt::format("rgbdslam: {} runs compared", runs.size());
  std::string html = report_assets::kTemplateHtml;
  // The big pieces go in last, so no placeholder text can appear inside them.
  replaceAll(html, "@TITLE@", escapeHtml(title));
  replaceAll(html, "@STYLE@", report_assets::kStyleCss);
  const std::string app = report_assets::kViewerJs, tables = report_assets::kReportJs;
  if (app.find("</script") != std::string::npos || tables.find("</script") != std::string::npos)
    fail("report: a page script contains </script");
  std::size_t p = html.find("@APP@");
  html.replace(p, 5, app);
  p = html.find("@REPORTJS@");
  html.replace(p, 10, tables);
  p = html.find("@DATA@");
  html.replace(p, 6, scriptSafeJson(data));
  p = html.find("@IMPORTMAP@");
  html.replace(p, 11, importMap(three));
  std::error_code ec;
  if (const fs::path parent = fs::path(options.out).parent_path(); !parent.empty()) fs::create_directories(parent, ec);
  writeFileAtomic(options.out, html);
  result.bytes = html.size();
  return result;
}

}  // namespace rgbdslam
