// The HTML report generator (src/report): mesh decimation against a brute-force twin, the page's contents for a
// fabricated run folder (with a stand-in three.js package), and the errors.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <set>

#include "rgbdslam/backend/pose_graph.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/io/ply.h"
#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/report/report.h"
#include "test_util.h"

namespace fs = std::filesystem;
using namespace rgbdslam;

namespace {

/// A wavy height field z = f(x, y) over [0, 1]^2, n x n quads, coloured by position.
TriangleMesh heightField(int n) {
  TriangleMesh m;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      const float x = float(i) / n, y = float(j) / n;
      m.vertices.emplace_back(x, y, 0.1f * std::sin(6.0f * x) * std::cos(4.0f * y));
      m.colours.push_back({static_cast<std::uint8_t>(255 * x), static_cast<std::uint8_t>(255 * y), 128});
    }
  auto id = [n](int i, int j) { return j * (n + 1) + i; };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return m;
}

/// Brute-force vertex clustering: std::map over integer cell triples, triangles as canonical triples in a set.
std::pair<std::set<std::array<long, 3>>, std::size_t> bruteClusters(const TriangleMesh& m, float cell) {
  std::map<std::array<long, 3>, int> cells;
  std::vector<int> remap;
  for (const auto& p : m.vertices) {
    const std::array<long, 3> key{long(std::floor(p.x() / cell)), long(std::floor(p.y() / cell)), long(std::floor(p.z() / cell))};
    remap.push_back(cells.try_emplace(key, int(cells.size())).first->second);
  }
  std::set<std::array<int, 3>> tris;
  std::set<int> used;
  for (const auto& t : m.triangles) {
    std::array<int, 3> a{remap[t[0]], remap[t[1]], remap[t[2]]};
    if (a[0] == a[1] || a[1] == a[2] || a[0] == a[2]) continue;
    std::rotate(a.begin(), std::min_element(a.begin(), a.end()), a.end());
    tris.insert(a);
    used.insert(a.begin(), a.end());
  }
  std::set<std::array<long, 3>> used_cells;
  for (const auto& [key, id] : cells)
    if (used.count(id)) used_cells.insert(key);
  return {used_cells, tris.size()};
}

void writeText(const fs::path& p, const std::string& s) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << s;
}

/// A stand-in for the npm package: the same layout and import structure as three.js's module build.
fs::path fakeThree(const fs::path& root) {
  const fs::path d = root / "three";
  writeText(d / "package.json", R"({"name": "three", "version": "0.0.0-test"})");
  writeText(d / "build" / "three.core.js", "export const REVISION = 'test';\n");
  writeText(d / "build" / "three.module.js", "import { REVISION } from './three.core.js';\nexport * from './three.core.js';\nexport const X = REVISION;\n");
  writeText(d / "examples" / "jsm" / "controls" / "OrbitControls.js", "import { REVISION } from 'three';\nexport class OrbitControls {}\n");
  return d;
}

Eigen::Isometry3d pose(double t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(std::cos(t), 0.1 * t, std::sin(t));
  T.linear() = Eigen::AngleAxisd(0.3 * t, Eigen::Vector3d::UnitY()).toRotationMatrix();
  return T;
}

/// A run folder as `rgbdslam run` leaves it: run.json, trajectory.txt, groundtruth.txt, mesh.ply, graph.g2o.
fs::path fakeRun(const fs::path& root, bool per_frame) {
  const fs::path d = root / "run";
  fs::create_directories(d);
  Trajectory est, gt;
  Eigen::Isometry3d T_gt_est = Eigen::Isometry3d::Identity();
  T_gt_est.translation() = Eigen::Vector3d(0.5, -0.2, 1.0);
  T_gt_est.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  for (int i = 0; i < 60; ++i) {
    const double t = 100.0 + i / 30.0;
    est.push_back({t, pose(t - 100.0)});
    gt.push_back({t, T_gt_est * pose(t - 100.0)});
  }
  writeTumTrajectory((d / "trajectory.txt").string(), est);
  writeTumTrajectory((d / "groundtruth.txt").string(), gt);
  writePly((d / "mesh.ply").string(), heightField(40));
  PoseGraph g;
  for (int i = 0; i < 3; ++i) g.T_world_node.push_back(pose(0.5 * i));
  PoseGraphEdge e01, e12, loop;
  e01.from = 0, e01.to = 1, e12.from = 1, e12.to = 2, loop.from = 0, loop.to = 2, loop.kind = EdgeKind::Loop;
  g.edges = {e01, e12, loop};
  writeG2o((d / "graph.g2o").string(), g);
  nlohmann::json run = {{"status", "completed"},
                        {"tracker", "tsdf+recovery"},
                        {"frames", 60},
                        {"dataset", {{"folder", "/nowhere/fake_seq"}, {"frames_available", 60}}},
                        {"timing", {{"median_ms_per_frame", 12.5}, {"wall_s", 2.0}, {"stages", {{"track", {{"median_ms", 5.0}, {"mean_ms", 5.5}}}}}}},
                        {"memory", {{"peak_rss_mb", 321.0}}},
                        {"tracking_failures", nlohmann::json::array({{{"index", 7}, {"timestamp", 100.2}, {"reason", "few inliers </script> <b>"}}})},
                        {"recovered_frames", nlohmann::json::array()},
                        {"frames_skipped", nlohmann::json::array()},
                        {"backend", {{"submaps", 3}, {"loops", {{"accepted", 1}, {"candidates", 2}}}}}};
  if (per_frame) run["timing"]["per_frame"] = {{"track", std::vector<double>(60, 5.0)}, {"integrate", std::vector<double>(60, 2.0)}};
  writeText(d / "run.json", run.dump(2));
  return d;
}

/// The JSON between <script type="application/json" id="report-data"> and </script>.
nlohmann::json pageData(const std::string& html) {
  const std::string open = "<script type=\"application/json\" id=\"report-data\">";
  const auto a = html.find(open);
  EXPECT_NE(a, std::string::npos);
  const auto b = html.find("</script>", a);
  return nlohmann::json::parse(html.substr(a + open.size(), b - a - open.size()));
}

}  // namespace

TEST(ReportDecimate, ClusteringMatchesBruteForce) {
  const TriangleMesh m = heightField(30);
  for (float cell : {0.01f, 0.05f, 0.13f}) {
    const TriangleMesh out = clusterVertices(m, cell);
    const auto [cells, triangles] = bruteClusters(m, cell);
    EXPECT_EQ(out.triangles.size(), triangles) << "cell " << cell;
    ASSERT_EQ(out.vertices.size(), cells.size()) << "cell " << cell;
    ASSERT_EQ(out.colours.size(), out.vertices.size());
    // Each merged vertex is the mean of its cell's members, so it lies in that cell.
    std::set<std::array<long, 3>> got;
    for (const auto& p : out.vertices)
      got.insert({long(std::floor(p.x() / cell)), long(std::floor(p.y() / cell)), long(std::floor(p.z() / cell))});
    EXPECT_EQ(got, cells);
    for (const auto& t : out.triangles)
      for (int k : t) ASSERT_LT(std::size_t(k), out.vertices.size());
  }
}

TEST(ReportDecimate, BudgetAndShape) {
  const TriangleMesh m = heightField(150);  // 45000 triangles
  EXPECT_EQ(decimateMesh(m, 50000).triangles.size(), m.triangles.size());  // within budget: unchanged
  const TriangleMesh d = decimateMesh(m, 4000);
  EXPECT_LE(d.triangles.size(), 4000u);
  EXPECT_GT(d.triangles.size(), 1000u);  // not needlessly coarse (the cell grows by 1.25x a pass)
  // The surface is kept: every vertex stays near the height field.
  for (const auto& p : d.vertices) EXPECT_NEAR(p.z(), 0.1f * std::sin(6.0f * p.x()) * std::cos(4.0f * p.y()), 0.03f);
  EXPECT_TRUE(decimateMesh(m, 0).triangles.empty());
}

TEST(Report, PageFromRunFolder) {
  const fs::path root = test::tempDir("_page");
  const fs::path three = fakeThree(root);
  const fs::path run = fakeRun(root, /*per_frame=*/true);
  ReportOptions o;
  o.runs = {run.string()};
  o.out = (run / "report.html").string();
  o.three_dir = three.string();
  o.max_triangles = 1000;
  const ReportResult r = writeReport(o);
  const std::string html = readFileBytes(o.out);
  EXPECT_EQ(r.bytes, html.size());
  // three.js behind an import map of data: URLs; its relative core import rewritten to the bare "three/core".
  EXPECT_NE(html.find("<script type=\"importmap\">"), std::string::npos);
  EXPECT_NE(html.find("\"three/core\":\"data:text/javascript;base64,"), std::string::npos);
  EXPECT_NE(html.find("\"three/addons/controls/OrbitControls.js\":\"data:text/javascript;base64,"), std::string::npos);
  EXPECT_EQ(html.find("./three.core.js"), std::string::npos);
  // Nothing refers to the network (the base64 modules aside, nothing even looks like a URL).
  EXPECT_EQ(html.find("http://"), std::string::npos);
  EXPECT_EQ(html.find("https://"), std::string::npos);
  // The data: the JSON survives a "</script>" inside a string.
  const nlohmann::json data = pageData(html);
  ASSERT_EQ(data["runs"].size(), 1u);
  const auto& d = data["runs"][0];
  EXPECT_EQ(d["run"]["tracking_failures"][0]["reason"], "few inliers </script> <b>");
  EXPECT_EQ(d["trajectory"]["p"].size(), 60u * 3);
  // The ground truth is drawn in the map's frame: ATE's alignment undoes the rigid offset of the fake ground truth.
  ASSERT_TRUE(d.contains("groundtruth"));
  for (std::size_t i = 0; i < 180; ++i) EXPECT_NEAR(d["groundtruth"]["p"][i].get<double>(), d["trajectory"]["p"][i].get<double>(), 1e-4);
  EXPECT_LT(d["evaluation"]["ate"]["rmse"].get<double>(), 1e-6);
  EXPECT_NE(d["plots"]["trajectory"].get<std::string>().find("<svg"), std::string::npos);
  EXPECT_EQ(d["plots"]["trajectory"].get<std::string>().find("xmlns"), std::string::npos);
  // Mesh decimated to the budget, base64 arrays of the advertised sizes.
  EXPECT_EQ(d["mesh"]["original_triangle_count"], 3200);
  const std::size_t tri = d["mesh"]["triangle_count"], verts = d["mesh"]["vertex_count"];
  EXPECT_LE(tri, 1000u);
  EXPECT_EQ(d["mesh"]["indices"].get<std::string>().size(), (tri * 12 + 2) / 3 * 4);
  EXPECT_EQ(d["mesh"]["vertices"].get<std::string>().size(), (verts * 12 + 2) / 3 * 4);
  // Sub-map frames and edges from graph.g2o.
  EXPECT_EQ(d["graph"]["nodes"].size(), 3u);
  ASSERT_EQ(d["graph"]["edges"].size(), 3u);
  int loops = 0;
  for (const auto& e : d["graph"]["edges"]) loops += e["loop"].get<bool>();
  EXPECT_EQ(loops, 1);
  const Eigen::Isometry3d T1 = pose(0.5);
  EXPECT_NEAR(d["graph"]["nodes"][1][12].get<double>(), T1.translation().x(), 1e-6);  // column-major
  // Per-frame timings present: no note about them.
  for (const auto& n : r.notes) EXPECT_EQ(n.find("per_frame"), std::string::npos) << n;
  fs::remove_all(root);
}

TEST(Report, ComparisonAndMissingPieces) {
  const fs::path root = test::tempDir("_compare");
  const fs::path three = fakeThree(root);
  const fs::path a = fakeRun(root / "a", false);
  const fs::path b = root / "b";
  fs::create_directories(b);
  writeText(b / "run.json", R"({"status": "completed", "frames": 0})");
  ReportOptions o;
  o.runs = {a.string(), b.string()};
  o.out = (root / "compare.html").string();
  o.three_dir = three.string();
  const ReportResult r = writeReport(o);
  const nlohmann::json data = pageData(readFileBytes(o.out));
  ASSERT_EQ(data["runs"].size(), 2u);
  EXPECT_FALSE(data["runs"][1].contains("mesh"));
  EXPECT_FALSE(data["runs"][1].contains("trajectory"));
  bool per_frame_note = false, mesh_note = false;
  for (const auto& n : r.notes) {
    per_frame_note |= n.find("timing.per_frame") != std::string::npos;
    mesh_note |= n.find("b: no mesh.ply") != std::string::npos;
  }
  EXPECT_TRUE(per_frame_note);
  EXPECT_TRUE(mesh_note);
  fs::remove_all(root);
}

TEST(Report, Errors) {
  const fs::path root = test::tempDir("_errors");
  const fs::path three = fakeThree(root);
  ReportOptions o;
  o.out = (root / "x.html").string();
  o.three_dir = three.string();
  o.runs = {(root / "missing").string()};
  try {
    writeReport(o);
    FAIL() << "no error for a missing folder";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("missing"), std::string::npos) << e.what();
  }
  fs::create_directories(root / "empty");
  o.runs = {(root / "empty").string()};
  EXPECT_THROW(writeReport(o), Error);
  writeText(root / "bad" / "run.json", "{ not json");
  o.runs = {(root / "bad").string()};
  try {
    writeReport(o);
    FAIL() << "no error for bad JSON";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("run.json"), std::string::npos) << e.what();
  }
  // three.js absent: the message says how to install it.
  o.runs = {fakeRun(root, false).string()};
  o.three_dir = (root / "no_three").string();
  try {
    writeReport(o);
    FAIL() << "no error without three.js";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("scripts/setup.sh"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(o.out));
  // The environment variable is the next place looked in.
  ::setenv("RGBDSLAM_THREE_DIR", three.string().c_str(), 1);
  EXPECT_EQ(threeJsDir(""), three.string());
  ::unsetenv("RGBDSLAM_THREE_DIR");
  fs::remove_all(root);
}
