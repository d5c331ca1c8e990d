// Issue 15 end to end: bad input to the rgbdslam binary ends with exit 2 and a message naming the file or
// flag and the problem, quickly and without reading unbounded input; a reused --out keeps no earlier files.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "test_util.h"

namespace fs = std::filesystem;

namespace {

struct Cli : ::testing::Test {
  void SetUp() override {
    binary = fs::path(RGBDSLAM_BIN_DIR) / "rgbdslam";
    if (!fs::exists(binary)) GTEST_SKIP() << "rgbdslam binary not built at " << binary;
    dir = rgbdslam::test::tempDir();
  }
  /// Exit code and output of `rgbdslam ARGS`, with a 60 s limit and 2 GB of address space (so that an
  /// unbounded read fails fast here instead of taking the machine).
  /// `environment`: NAME=VALUE assignments for the command.
  std::pair<int, std::string> run(const std::string& args, const std::string& environment = "") {
    const std::string log = (dir / "log.txt").string();
    const std::string cmd = "ulimit -v 2000000; " + environment + " timeout 60 " + binary.string() + " " + args +
                            " > " + log + " 2>&1";
    const int status = std::system(cmd.c_str());
    std::ifstream f(log);
    return {WEXITSTATUS(status), std::string(std::istreambuf_iterator<char>(f), {})};
  }
  void write(const fs::path& p, const std::string& text) {
    fs::create_directories(p.parent_path());
    std::ofstream(p, std::ios::binary) << text;
  }
  /// A one-frame-list dataset folder whose camera.yaml is `camera` (the images need not exist: the checks
  /// come first).
  fs::path dataset(const std::string& name, const std::string& camera) {
    const fs::path d = dir / name;
    write(d / "rgb.txt", "1.0 rgb/1.png\n2.0 rgb/2.png\n");
    write(d / "depth.txt", "1.0 depth/1.png\n2.0 depth/2.png\n");
    write(d / "camera.yaml", camera);
    return d;
  }
  fs::path binary, dir;
};

#define EXPECT_EXIT2_MENTIONING(args, ...)                                                       \
  do {                                                                                           \
    const auto [code_, text_] = run(args);                                                       \
    EXPECT_EQ(code_, 2) << args << "\n" << text_;                                                \
    for (const std::string& part_ : std::initializer_list<std::string>{__VA_ARGS__})             \
      EXPECT_NE(text_.find(part_), std::string::npos) << "'" << part_ << "' not in: " << text_;  \
  } while (0)

const std::string kCamera = "width: 640\nheight: 480\nfx: 500\nfy: 500\ncx: 320\ncy: 240\n";

TEST_F(Cli, RunRefusesBadOptionsOnEveryPath) {
  fs::create_directories(dir / "a_folder");
  EXPECT_EXIT2_MENTIONING("run --config " + (dir / "a_folder").string(), "a_folder", "is a folder");
  EXPECT_EXIT2_MENTIONING("run --max-frames -1", "max_frames");
  EXPECT_EXIT2_MENTIONING("run --synthetic-frames 1000000000", "synthetic.frames");
  write(dir / "c.yaml", "rpe_delta: 0\n");
  EXPECT_EXIT2_MENTIONING("run --config " + (dir / "c.yaml").string(), "c.yaml", "rpe_delta");
  write(dir / "voxel.yaml", "tracker:\n  mapping:\n    voxel_size: 0.00001\n");
  EXPECT_EXIT2_MENTIONING("run --config " + (dir / "voxel.yaml").string(), "voxel.yaml", "voxel_size");
  write(dir / "prefault.yaml", "prefault_mb: -2\n");
  EXPECT_EXIT2_MENTIONING("run --config " + (dir / "prefault.yaml").string(), "prefault.yaml", "prefault_mb");
  write(dir / "dup.yaml", "max_frames: 3\nmax_frames: 4\n");
  EXPECT_EXIT2_MENTIONING("run --config " + (dir / "dup.yaml").string(), "dup.yaml", "twice");
  write(dir / "inf.yaml", "tracker: {icp: {max_distance: .inf}}\n");
  EXPECT_EXIT2_MENTIONING("run --config " + (dir / "inf.yaml").string(), "inf.yaml", "finite");
}

TEST_F(Cli, RunRefusesBadDatasetsUpFront) {
  const std::string out = " --quiet --out " + (dir / "out").string();
  EXPECT_EXIT2_MENTIONING("run --dataset " + dataset("noscale", kCamera).string() + out, "camera.yaml",
                          "depth_scale");
  EXPECT_EXIT2_MENTIONING(
      "run --dataset " + dataset("inf", "width: 640\nheight: 480\nfx: .inf\nfy: 500\ncx: 320\ncy: 240\ndepth_scale: 1000\n").string() + out,
      "camera.yaml", "fx", "finite");
  EXPECT_EXIT2_MENTIONING(
      "run --dataset " + dataset("tiny", "width: 1\nheight: 1\nfx: 1\nfy: 1\ncx: 0\ncy: 0\ndepth_scale: 1000\n").string() + out,
      "1x1", "too small");
  const fs::path dev = dataset("device", kCamera + "depth_scale: 1000\n");
  fs::remove(dev / "rgb.txt");
  fs::create_symlink("/dev/zero", dev / "rgb.txt");
  EXPECT_EXIT2_MENTIONING("run --dataset " + dev.string() + out, "rgb.txt", "device");
  const fs::path folder_list = dataset("folder_list", kCamera + "depth_scale: 1000\n");
  fs::remove(folder_list / "rgb.txt");
  fs::create_directories(folder_list / "rgb.txt");
  EXPECT_EXIT2_MENTIONING("run --dataset " + folder_list.string() + out, "rgb.txt", "is a folder");
  write(dir / "file_out", "x");
  EXPECT_EXIT2_MENTIONING("run --quiet --out " + (dir / "file_out").string(), "file_out", "is a file");
}

TEST_F(Cli, OtherCommandsRefuseBadFlags) {
  EXPECT_EXIT2_MENTIONING("synth --frames 1000000000 --out " + (dir / "s").string(), "--frames");
  EXPECT_FALSE(fs::exists(dir / "s" / "rgb"));
  EXPECT_EXIT2_MENTIONING("synth --seed -1 --out " + (dir / "s").string(), "--seed");
  write(dir / "gt.txt", "1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1\n3.0 0 0 0 0 0 0 1\n");
  fs::create_directories(dir / "json_folder");
  const auto [code, text] = run("eval --gt " + (dir / "gt.txt").string() + " --est " + (dir / "gt.txt").string() +
                                " --json " + (dir / "json_folder").string());
  EXPECT_EQ(code, 2) << text;
  EXPECT_NE(text.find("is a folder"), std::string::npos) << text;
  EXPECT_EQ(text.find("Success"), std::string::npos) << text;
  EXPECT_EXIT2_MENTIONING("bench grid --dataset /nonexistent --translation-steps 0", "steps");
}

TEST_F(Cli, ReusedOutKeepsOnlyThisRunsFiles) {
  const fs::path out = dir / "out";
  for (const char* name : {"mesh.ply", "view_0.png", "odometry_trajectory.txt", "trajectory.txt", "cloud.ply"})
    write(out / name, "from an earlier run");
  write(out / "run.json", "{\"status\": \"completed\", \"outputs\": {\"trajectory\": \"" + (out / "trajectory.txt").string() + "\"}}");
  // This run fails (a dataset with no camera scale): none of the earlier files may survive to look like its own.
  EXPECT_EXIT2_MENTIONING("run --quiet --dataset " + dataset("bad", kCamera).string() + " --out " + out.string(),
                          "depth_scale");
  for (const char* name : {"mesh.ply", "view_0.png", "odometry_trajectory.txt", "trajectory.txt", "cloud.ply"})
    EXPECT_FALSE(fs::exists(out / name)) << name;
}

TEST_F(Cli, SigtermWritesTheTrajectorySoFarAndRunJsonSaysInterrupted) {
  const fs::path out = dir / "sig";
  // Far more frames than the test waits for. SIGTERM is sent once the run reports progress (its first line comes
  // after 2 s of frames), not after a fixed delay: under a loaded ctest -j2 a fixed 5 s could end the run before it
  // had tracked a frame.
  const std::string log_path = (dir / "sig.log").string();
  const std::string cmd = binary.string() + " run --no-backend --tracker icp-p2l-projective --synthetic-frames 100000 --out " +
                          out.string() + " > " + log_path + " 2>&1 & pid=$!; i=0; while [ $i -lt 1200 ] && ! grep -q 'frames/s' " +
                          log_path + "; do sleep 0.05; i=$((i+1)); done; kill -TERM $pid; wait $pid";
  const int status = std::system(cmd.c_str());
  std::ifstream log(dir / "sig.log");
  const std::string text((std::istreambuf_iterator<char>(log)), {});
  EXPECT_EQ(WEXITSTATUS(status), 128 + 15) << text;  // 143: ended by SIGTERM, after writing
  std::ifstream j(out / "run.json");
  ASSERT_TRUE(j.good()) << text;
  const std::string report((std::istreambuf_iterator<char>(j)), {});
  EXPECT_NE(report.find("\"status\": \"interrupted\""), std::string::npos);
  EXPECT_NE(report.find("SIGTERM"), std::string::npos);
  std::ifstream t(out / "trajectory.txt");
  ASSERT_TRUE(t.good()) << text;
  int poses = 0;
  for (std::string line; std::getline(t, line);) poses += !line.empty() && line[0] != '#';
  EXPECT_GT(poses, 0);
  EXPECT_LT(poses, 100000);
  for (const auto& e : fs::directory_iterator(out))  // no half-written file under any name
    EXPECT_NE(e.path().extension(), ".tmp") << e.path();
}

}  // namespace

TEST_F(Cli, AFailureBeforeTheFirstPoseDoesNotClaimATrajectory) {
  // The first depth image is a device: the run fails before any pose. The message must not point at a
  // trajectory.txt that was never written (it once said "the 0 poses before it are in .../trajectory.txt").
  const fs::path d = dataset("device", kCamera + "depth_scale: 5000\n");
  fs::create_directories(d / "depth");
  fs::create_symlink("/dev/zero", d / "depth" / "1.png");
  const fs::path out = dir / "out_device";
  EXPECT_EXIT2_MENTIONING("run --quiet --no-report --dataset " + d.string() + " --out " + out.string(), "1.png",
                          "not a regular file", "no pose was estimated");
  EXPECT_FALSE(fs::exists(out / "trajectory.txt"));
  EXPECT_TRUE(fs::exists(out / "run.json"));
}

TEST_F(Cli, EveryRgbdslamSimdWordRunsTheLandmarkTrackerAndAnUnknownOneIsNamed) {
  // One vocabulary for every kernel (core/simd.h): the search kernels used to refuse "auto", the others "best".
  // A path the CPU lacks (avx512 on an AVX2-only CPU) is capped, as for the other kernels.
  const std::string args = "run --quiet --no-report --no-backend --dataset synthetic --synthetic-frames 3 "
                           "--tracker icp-photogeo-rbc-approx --out " + (dir / "out").string();
  for (const char* word : {"auto", "scalar", "sse4", "avx2", "avx512"}) {
    const auto [code, text] = run(args, std::string("RGBDSLAM_SIMD=") + word);
    EXPECT_EQ(code, 0) << word << "\n" << text;
  }
  const auto [code, text] = run(args, "RGBDSLAM_SIMD=best");
  EXPECT_NE(code, 0);
  EXPECT_NE(text.find("RGBDSLAM_SIMD"), std::string::npos) << text;
  EXPECT_NE(text.find("'best'"), std::string::npos) << text;
}
