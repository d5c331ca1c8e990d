// `rgbdslam run` with the back-end: its outputs (optimised and odometry trajectories, graph.g2o, cloud.ply, the
// run.json "backend" block), --no-backend, and the synchronous mode's bit-identical runs.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <unistd.h>

#include "rgbdslam/backend/pose_graph.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/io/ply.h"
#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/synth/generator.h"
#include "test_util.h"

using namespace rgbdslam;
namespace fs = std::filesystem;

namespace {

const std::string& movingSequence() {
  static const std::string dir = [] {
    const fs::path d = rgbdslam::test::processTempRoot() / "backend_sequence";
    fs::remove_all(d);
    synth::SynthOptions so;
    so.trajectory = "loop";
    so.frames = 45;  // a short loop: the camera moves ~0.6 m, so there are several sub-maps
    synth::writeSequence(so, d.string());
    return d.string();
  }();
  return dir;
}

RunOptions backendRun(const fs::path& out) {
  RunOptions o;
  o.dataset = movingSequence();
  o.out = out.string();
  o.quiet = true;
  o.backend.sync = true;
  o.backend.submap_translation = 0.1;
  return o;
}

}  // namespace

TEST(PipelineBackend, WritesOutputsAndSyncRunsAreBitIdentical) {
  const fs::path a = test::tempDir("_a"), b = test::tempDir("_b");
  const RunSummary s = runOdometry(backendRun(a));
  runOdometry(backendRun(b));
  for (const char* f : {"trajectory.txt", "odometry_trajectory.txt", "graph.g2o", "cloud.ply", "mesh.ply",
                        "odometry_mesh.ply", "run.json"})
    ASSERT_TRUE(fs::exists(a / f)) << f;
  EXPECT_EQ(readFileBytes((a / "mesh.ply").string()), readFileBytes((b / "mesh.ply").string()));
  EXPECT_EQ(readFileBytes((a / "trajectory.txt").string()), readFileBytes((b / "trajectory.txt").string()));
  EXPECT_EQ(readFileBytes((a / "graph.g2o").string()), readFileBytes((b / "graph.g2o").string()));
  EXPECT_EQ(readFileBytes((a / "cloud.ply").string()), readFileBytes((b / "cloud.ply").string()));
  EXPECT_EQ(readTumTrajectory((a / "trajectory.txt").string()).size(), 45u);
  EXPECT_EQ(readTumTrajectory((a / "odometry_trajectory.txt").string()).size(), 45u);
  const PoseGraph g = readG2o((a / "graph.g2o").string());
  EXPECT_GE(g.T_world_node.size(), 3u);
  EXPECT_FALSE(readPlyPoints((a / "cloud.ply").string()).points.empty());
  std::ifstream f(a / "run.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  const auto& be = j.at("backend");
  EXPECT_EQ(be.at("mode"), "sync");
  EXPECT_EQ(be.at("submaps").get<std::size_t>(), g.T_world_node.size());
  EXPECT_TRUE(be.at("odometry_ate").contains("rmse"));
  EXPECT_TRUE(j.at("ate").contains("rmse"));
  for (const char* k : {"tracking", "registration", "loop_search", "optimisation", "map_creation"})
    EXPECT_TRUE(be.at("timing").contains(k)) << k;
  EXPECT_TRUE(be.at("queues").contains("submap_queue"));
  // The default sub-map model is the TSDF: mesh.ply is its sub-maps' meshes at the optimised poses, the tracker's
  // single volume is odometry_mesh.ply.
  EXPECT_EQ(be.at("map").at("model"), "tsdf");
  const TriangleMesh mesh = readPlyMesh((a / "mesh.ply").string());
  EXPECT_GT(mesh.triangles.size(), 1000u);
  EXPECT_EQ(be.at("map").at("mesh_vertices").get<std::size_t>(), mesh.vertices.size());
  EXPECT_EQ(j.at("outputs").at("mesh"), (a / "mesh.ply").string());
  EXPECT_EQ(j.at("outputs").at("odometry_mesh"), (a / "odometry_mesh.ply").string());
  EXPECT_TRUE(s.ate_rmse.has_value());
}

TEST(PipelineBackend, NoBackendWritesOdometryOnly) {
  const fs::path out = test::tempDir();
  RunOptions o = backendRun(out);
  o.backend.enabled = false;
  o.max_frames = 10;
  runOdometry(o);
  EXPECT_TRUE(fs::exists(out / "trajectory.txt"));
  EXPECT_FALSE(fs::exists(out / "graph.g2o"));
  std::ifstream f(out / "run.json");
  EXPECT_FALSE(nlohmann::json::parse(f).contains("backend"));
}

TEST(PipelineBackend, BackendKeysRoundTripThroughYaml) {
  RunOptions o;
  applyYamlConfig("backend:\n  submap_translation: 0.5\n  loop_loss: huber\n  sync: true\n", "test.yaml", o);
  EXPECT_DOUBLE_EQ(o.backend.submap_translation, 0.5);
  EXPECT_EQ(o.backend.optimizer.loop_loss, "huber");
  EXPECT_TRUE(o.backend.sync);
  RunOptions back;
  applyYamlConfig(configToYaml(o), "printed", back);
  EXPECT_EQ(configToJson(back), configToJson(o));
  RunOptions cloud_model;
  applyYamlConfig("backend:\n  submap_model: point-cloud\n", "test.yaml", cloud_model);
  EXPECT_EQ(cloud_model.backend.submap_model, SubmapModelKind::PointCloud);
  EXPECT_EQ(o.backend.submap_model, SubmapModelKind::Tsdf);
  EXPECT_NE(test::errorOf([] {
              RunOptions x;
              applyYamlConfig("backend:\n  submap_model: voxels\n", "bad.yaml", x);
            }).find("voxels"),
            std::string::npos);
  EXPECT_NE(test::errorOf([] {
              RunOptions x;
              applyYamlConfig("backend:\n  loop_loss: tukey\n", "bad.yaml", x);
            }).find("tukey"),
            std::string::npos);
  EXPECT_NE(test::errorOf([] {
              RunOptions x;
              applyYamlConfig("backend:\n  submap_translations: 1\n", "bad.yaml", x);
            }).find("submap_translations"),
            std::string::npos);
}
