// Issue 15: bounded reads with truthful messages, checked numbers in camera files, atomic writes under a
// full disk, the output folder of a run, and graceful interruption.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/interrupt.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/io/image_io.h"
#include "rgbdslam/io/output_folder.h"
#include "test_util.h"

using namespace rgbdslam;
namespace fs = std::filesystem;

namespace {

using test::errorOf;

void writeText(const fs::path& path, const std::string& text) { std::ofstream(path, std::ios::binary) << text; }

#define EXPECT_ERROR_HAS(statement, ...)                                                                 \
  do {                                                                                                   \
    const std::string message_ = errorOf([&] { statement; });                                            \
    EXPECT_FALSE(message_.empty()) << #statement " did not throw Error";                                 \
    for (const std::string& part_ : std::initializer_list<std::string>{__VA_ARGS__})                     \
      EXPECT_NE(message_.find(part_), std::string::npos) << "'" << part_ << "' not in: " << message_;    \
  } while (0)

/// Limits the size of any file this process writes (write() then fails with EFBIG, as on a full disk).
struct FileSizeLimit {
  explicit FileSizeLimit(rlim_t bytes) {
    std::signal(SIGXFSZ, SIG_IGN);
    getrlimit(RLIMIT_FSIZE, &old);
    rlimit r = old;
    r.rlim_cur = bytes;
    setrlimit(RLIMIT_FSIZE, &r);
  }
  ~FileSizeLimit() { setrlimit(RLIMIT_FSIZE, &old); }
  rlimit old{};
};

// ---- class 1: reads are bounded

TEST(Hardening, DeviceFilesAndHugeFilesAreRefusedNotRead) {
  EXPECT_ERROR_HAS(readFileBytes("/dev/zero"), "/dev/zero", "device");
  EXPECT_ERROR_HAS(readColour("/dev/zero"), "/dev/zero", "not a regular file");
  EXPECT_ERROR_HAS(readDepth("/dev/urandom", DepthEncoding{}), "/dev/urandom");
  const auto dir = test::tempDir();
  writeText(dir / "big.txt", std::string(5000, 'x'));
  EXPECT_ERROR_HAS(readFileBytes((dir / "big.txt").string(), 4096), "big.txt", "at most");
}

TEST(Hardening, ImageHeaderClaimingAHugeImageIsRefusedBeforeDecoding) {
  // A PNG signature and an IHDR chunk claiming 100000 x 100000 pixels (the rest is missing).
  std::string png("\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR", 16);
  for (std::uint32_t v : {100000u, 100000u})
    for (int s = 24; s >= 0; s -= 8) png += char((v >> s) & 0xff);
  png += std::string("\x10\0\0\0\0\0\0\0\0IEND\xae\x42\x60\x82", 17);
  const auto dir = test::tempDir();
  writeText(dir / "huge.png", png);
  EXPECT_ERROR_HAS(readDepth((dir / "huge.png").string(), DepthEncoding{}), "huge.png", "100000x100000");
}

// ---- class 2: every number checked

TEST(Hardening, NonFiniteCameraValuesAreRefused) {
  const auto dir = test::tempDir();
  const std::string ok = "width: 640\nheight: 480\nfx: 500\nfy: 500\ncx: 320\ncy: 240\ndepth_scale: 1000\n";
  auto read = [&](const char* name, const std::string& text) {
    writeText(dir / name, text);
    readCameraYaml((dir / name).string());
  };
  EXPECT_NO_THROW(read("ok.yaml", ok));
  EXPECT_ERROR_HAS(read("inf.yaml", "width: 640\nheight: 480\nfx: .inf\nfy: 500\ncx: 320\ncy: 240\ndepth_scale: 1000\n"),
                   "inf.yaml", "fx", "finite");
  EXPECT_ERROR_HAS(read("nan.yaml", "width: 640\nheight: 480\nfx: 500\nfy: 500\ncx: .nan\ncy: 240\ndepth_scale: 1000\n"),
                   "nan.yaml", "cx", "finite");
  EXPECT_ERROR_HAS(read("dist.yaml", ok + "distortion: [0.1, .nan, 0, 0, 0]\n"), "dist.yaml", "distortion", "finite");
  EXPECT_ERROR_HAS(read("scale.yaml", "width: 640\nheight: 480\nfx: 500\nfy: 500\ncx: 320\ncy: 240\ndepth_scale: -5\n"),
                   "scale.yaml", "depth_scale");
  EXPECT_ERROR_HAS(read("far.yaml", "width: 640\nheight: 480\nfx: 500\nfy: 500\ncx: 1e9\ncy: 240\ndepth_scale: 1000\n"),
                   "far.yaml", "cx");
}

// ---- class 3: nothing silently defaulted

TEST(Hardening, CameraFileWithoutDepthScaleOrWithDuplicatesIsAnError) {
  const auto dir = test::tempDir();
  writeText(dir / "noscale.yaml", "width: 640\nheight: 480\nfx: 500\nfy: 500\ncx: 320\ncy: 240\n");
  EXPECT_ERROR_HAS(readCameraYaml((dir / "noscale.yaml").string()), "noscale.yaml", "depth_scale", "missing");
  writeText(dir / "nocx.yaml", "width: 640\nheight: 480\nfx: 500\nfy: 500\ncy: 240\ndepth_scale: 1000\n");
  EXPECT_ERROR_HAS(readCameraYaml((dir / "nocx.yaml").string()), "nocx.yaml", "'cx' is missing");
  writeText(dir / "twice.yaml",
            "width: 640\nheight: 480\nfx: 500\nfx: 600\nfy: 500\ncx: 320\ncy: 240\ndepth_scale: 1000\n");
  EXPECT_ERROR_HAS(readCameraYaml((dir / "twice.yaml").string()), "twice.yaml", "'fx' is given twice");
}

// ---- class 4: inputs too small for the pyramid are an error that says so

TEST(Hardening, TinyCameraIsRefusedWithAReason) {
  const auto dir = test::tempDir();
  writeText(dir / "tiny.yaml", "width: 1\nheight: 1\nfx: 1\nfy: 1\ncx: 0\ncy: 0\ndepth_scale: 1000\n");
  EXPECT_ERROR_HAS(readCameraYaml((dir / "tiny.yaml").string()), "tiny.yaml", "1x1", "too small");
}

// ---- class 6: messages say what is wrong

TEST(Hardening, MessagesNameTheRealProblem) {
  const auto dir = test::tempDir();
  fs::create_symlink(dir / "loop_a", dir / "loop_b");
  fs::create_symlink(dir / "loop_b", dir / "loop_a");
  EXPECT_ERROR_HAS(readListFile((dir / "loop_a").string()), "loop_a", "symlink loop");
  fs::create_directories(dir / "rgb.txt");
  EXPECT_ERROR_HAS(readListFile((dir / "rgb.txt").string()), "rgb.txt", "is a folder");
  EXPECT_ERROR_HAS(readListFile((dir / "nothing.txt").string()), "nothing.txt", "missing");
  fs::create_symlink(dir / "gone.txt", dir / "dangling.txt");
  EXPECT_ERROR_HAS(readListFile((dir / "dangling.txt").string()), "dangling.txt", "broken symlink");
  const char binary[] = "1.0 a.png\n\x01\x02\0\xff garbage\n";  // a NUL inside: the length from the array
  writeText(dir / "binary.txt", std::string(binary, sizeof(binary) - 1));
  EXPECT_ERROR_HAS(readListFile((dir / "binary.txt").string()), "binary.txt", "binary", "line 2");
  writeText(dir / "ctrl.txt", "1.0 a.png\n\x1b[31mred\n");
  const std::string e = errorOf([&] { readListFile((dir / "ctrl.txt").string()); });
  EXPECT_NE(e.find("\\x1b[31mred"), std::string::npos) << e;
  EXPECT_EQ(e.find('\x1b'), std::string::npos) << "raw escape byte sent to the terminal: " << e;
  // A UTF-8 BOM at the start of a list is dropped, not part of the first timestamp.
  writeText(dir / "bom.txt", "\xef\xbb\xbf" "1.0 a.png\n2.0 b.png\n");
  EXPECT_EQ(readListFile((dir / "bom.txt").string()).size(), 2u);
  EXPECT_ERROR_HAS(writeFileAtomic(dir.string(), "x"), "is a folder");
  EXPECT_ERROR_HAS(writeFileAtomic((dir / "no" / "such" / "f.json").string(), "x"), "does not exist");
}

// ---- class 5: outputs that do not lie

TEST(Hardening, FullDiskKeepsTheEarlierFileAndLeavesNoTemporary) {
  const auto dir = test::tempDir();
  const std::string path = (dir / "trajectory.txt").string();
  writeFileAtomic(path, "old\n");
  {
    FileSizeLimit limit(1000);  // like a disk with 1000 bytes left
    EXPECT_ERROR_HAS(writeFileAtomic(path, std::string(5000, 'n')), "trajectory.txt.tmp");
  }
  std::ifstream in(path);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(text, "old\n");
  EXPECT_FALSE(fs::exists(path + ".tmp"));
}

TEST(Hardening, OutputFolderIsCheckedBeforeWork) {
  const auto dir = test::tempDir();
  writeText(dir / "a_file", "x");
  EXPECT_ERROR_HAS(OutputFolder((dir / "a_file").string()), "a_file", "is a file");
  EXPECT_NO_THROW(OutputFolder((dir / "new" / "nested").string()));
  {
    FileSizeLimit limit(0);  // nothing can be written: found by the probe, before any tracking
    EXPECT_ERROR_HAS(OutputFolder((dir / "full").string()), "full", "not writable");
  }
  if (geteuid() == 0) GTEST_SKIP() << "running as root: a chmod 0555 folder stays writable";
  fs::create_directories(dir / "ro");
  fs::permissions(dir / "ro", fs::perms::owner_read | fs::perms::owner_exec);
  EXPECT_ERROR_HAS(OutputFolder((dir / "ro").string()), "ro", "not writable");
  fs::permissions(dir / "ro", fs::perms::owner_all);
}

TEST(Hardening, OutputFolderRemovesOnlyThePreviousRunsFiles) {
  const auto dir = test::tempDir();
  const fs::path out = dir / "out";
  fs::create_directories(out / "dataset");
  for (const char* name : {"mesh.ply", "view_0.png", "view_1.png", "odometry_trajectory.txt", "trajectory.txt",
                           "cloud.ply.tmp", "mine.txt", "errors.svg"})
    writeText(out / name, "old");
  writeText(dir / "outside.txt", "keep");
  const nlohmann::json previous = {
      {"status", "completed"},
      {"outputs",
       {{"trajectory", (out / "trajectory.txt").string()},
        {"plots", {(out / "errors.svg").string()}},
        {"backend", {{"odometry_trajectory", (out / "odometry_trajectory.txt").string()}}},
        {"evil", (dir / "outside.txt").string()},
        {"relative", "../outside.txt"}}}};
  writeText(out / "run.json", previous.dump());
  OutputFolder folder(out.string());
  const auto removed = folder.removePreviousRun({"mesh.ply", "view_*"});
  EXPECT_EQ(removed.size(), 8u);
  for (const char* gone : {"mesh.ply", "view_0.png", "view_1.png", "odometry_trajectory.txt", "trajectory.txt",
                           "cloud.ply.tmp", "errors.svg", "run.json"})
    EXPECT_FALSE(fs::exists(out / gone)) << gone;
  EXPECT_TRUE(fs::exists(out / "mine.txt"));      // not ours: kept
  EXPECT_TRUE(fs::exists(dir / "outside.txt"));   // listed, but outside the folder: kept
  EXPECT_TRUE(fs::is_directory(out / "dataset"));  // folders are never removed
  folder.write("trajectory.txt", "new\n");
  EXPECT_EQ(folder.written(), std::vector<std::string>{(out / "trajectory.txt").string()});
}

TEST(Hardening, SignalSetsTheFlagTheLoopPolls) {
  clearInterrupt();
  {
    InterruptGuard guard;
    EXPECT_FALSE(interruptRequested());
    std::raise(SIGTERM);  // the process survives: the handler only sets the flag
    EXPECT_TRUE(interruptRequested());
    EXPECT_STREQ(interruptSignalName(), "SIGTERM");
    EXPECT_THROW(InterruptGuard second, Error);
  }
  clearInterrupt();
  struct sigaction now {};
  sigaction(SIGINT, nullptr, &now);
  EXPECT_EQ(now.sa_handler, SIG_DFL);  // restored
}

}  // namespace
