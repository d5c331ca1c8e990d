// TUM-layout datasets: associate.py's list parsing and greedy association, camera.yaml and header
// detection, every shared dataset, and a clear Error naming the file for each kind of bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/image_io.h"
#include "test_util.h"

using namespace rgbdslam;
namespace fs = std::filesystem;

namespace {

using test::errorOf;

#define EXPECT_ERROR_MENTIONS(statement, ...)                                        \
  do {                                                                               \
    const std::string message_ = errorOf([&] { statement; });                        \
    for (const std::string& part_ : std::initializer_list<std::string>{__VA_ARGS__})                                  \
      EXPECT_NE(message_.find(part_), std::string::npos) << "'" << part_ << "' not in: " << message_; \
  } while (0)

void writeText(const fs::path& path, const std::string& text) { std::ofstream(path) << text; }

using Matches = std::vector<std::pair<std::size_t, std::size_t>>;

/// associate.py's associate(), transcribed literally (all pairs, sort, greedy) as the reference.
Matches associatePy(const std::vector<double>& a, const std::vector<double>& b, double offset, double max_difference) {
  std::vector<std::tuple<double, double, double, std::size_t, std::size_t>> potential;
  for (std::size_t i = 0; i < a.size(); ++i)
    for (std::size_t j = 0; j < b.size(); ++j)
      if (std::abs(a[i] - (b[j] + offset)) < max_difference) potential.emplace_back(std::abs(a[i] - (b[j] + offset)), a[i], b[j], i, j);
  std::sort(potential.begin(), potential.end());
  std::vector<bool> a_free(a.size(), true), b_free(b.size(), true);
  Matches matches;
  for (const auto& [diff, ta, tb, i, j] : potential)
    if (a_free[i] && b_free[j]) {
      a_free[i] = b_free[j] = false;
      matches.emplace_back(i, j);
    }
  std::sort(matches.begin(), matches.end());
  return matches;
}

/// A two-frame TUM sequence in a temporary folder: tum_fr1_xyz_pair's lists and images, no ground truth.
fs::path makeSmallDataset(const std::string& source, bool with_camera_yaml = true) {
  const fs::path dir = test::tempDir();
  for (const char* name : {"rgb.txt", "depth.txt"}) fs::copy_file(fs::path(source) / name, dir / name);
  if (with_camera_yaml) fs::copy_file(fs::path(source) / "camera.yaml", dir / "camera.yaml");
  fs::copy(fs::path(source) / "rgb", dir / "rgb");
  fs::copy(fs::path(source) / "depth", dir / "depth");
  return dir;
}

std::string readText(const fs::path& path) { return readFileBytes(path.string()); }

}  // namespace

// ---- association ----

TEST(Associate, GreedyByDifferenceDiffersFromNearestNeighbour) {
  // Nearest neighbour pairs both rgb stamps with depth 1.010 (or, one at a time, 1.000->1.010 and
  // 1.012->1.025). associate.py takes the smallest difference first (1.012, 1.010) and then has no
  // candidate left for 1.000 (1.025 is 0.025 away): one match only.
  const std::vector<double> rgb{1.000, 1.012}, depth{1.010, 1.025};
  EXPECT_EQ(associateStamps(rgb, depth), (Matches{{1, 0}}));
  EXPECT_EQ(associatePy(rgb, depth, 0.0, 0.02), (Matches{{1, 0}}));
  // With a wider window 1.000 gets 1.025.
  EXPECT_EQ(associateStamps(rgb, depth, 0.0, 0.03), (Matches{{0, 1}, {1, 0}}));
}

TEST(Associate, StrictWindowOffsetTiesAndOrder) {
  // Binary-exact values so the comparisons are exact: |a - b| < max_difference is strict.
  EXPECT_TRUE(associateStamps({0.5}, {0.25}, 0.0, 0.25).empty());
  EXPECT_EQ(associateStamps({0.5}, {0.375}, 0.0, 0.25), (Matches{{0, 0}}));
  EXPECT_EQ(associateStamps({10.0}, {9.0}, 1.0), (Matches{{0, 0}}));  // a is compared with b + offset
  EXPECT_TRUE(associateStamps({10.0}, {9.0}, 0.0).empty());
  // A tie in difference goes to the smaller b, as Python's tuple sort does.
  EXPECT_EQ(associateStamps({1.0}, {0.75, 1.25}, 0.0, 0.5), (Matches{{0, 0}}));
  // Output sorted by the first stamp even when the inputs are not sorted.
  EXPECT_EQ(associateStamps({3.0, 1.0, 2.0}, {2.001, 0.999, 3.002}), (Matches{{1, 1}, {2, 0}, {0, 2}}));
}

TEST(Associate, MatchesLiteralAssociatePyOnRandomStreams) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-0.02, 0.02), gap(0.0, 0.06);
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<double> a, b;
    double ta = 100.0, tb = 100.0;
    for (int k = 0; k < 60; ++k) {
      a.push_back(ta += 0.005 + gap(rng));
      b.push_back(tb += 0.005 + gap(rng) + (k % 7 == 0 ? jitter(rng) : 0.0));
    }
    const double offset = trial % 3 == 0 ? jitter(rng) : 0.0;
    EXPECT_EQ(associateStamps(a, b, offset, 0.02), associatePy(a, b, offset, 0.02)) << "trial " << trial;
  }
}

// ---- list files ----

TEST(ListFile, ParsesLikeReadFileList) {
  const auto dir = test::tempDir();
  writeText(dir / "list.txt", "# comment\n\n1.5,a.png\n2.0\tb.png extra fields\r\n  \n3e0 c.png\n");
  const auto entries = readListFile((dir / "list.txt").string());
  ASSERT_EQ(entries.size(), 3u);
  EXPECT_EQ(entries[0].timestamp, 1.5);
  EXPECT_EQ(entries[0].path, "a.png");
  EXPECT_EQ(entries[1].path, "b.png");
  EXPECT_EQ(entries[2].timestamp, 3.0);
  EXPECT_EQ(entries[2].path, "c.png");
}

TEST(ListFile, BadListsNameFileAndLine) {
  const auto dir = test::tempDir();
  auto read = [&](const char* name, const std::string& text) {
    writeText(dir / name, text);
    readListFile((dir / name).string());
  };
  EXPECT_ERROR_MENTIONS(readListFile((dir / "none.txt").string()), "none.txt", "missing");
  EXPECT_ERROR_MENTIONS(read("empty.txt", "# only comments\n# timestamp filename\n"), "empty.txt", "no entries");
  EXPECT_ERROR_MENTIONS(read("order.txt", "#\n1.0 a.png\n3.0 b.png\n2.0 c.png\n"), "order.txt", "line 4");
  EXPECT_ERROR_MENTIONS(read("dup.txt", "1.0 a.png\n1.0 b.png\n"), "dup.txt", "line 2");
  EXPECT_ERROR_MENTIONS(read("text.txt", "1.0 a.png\nabc b.png\n"), "text.txt", "line 2", "abc");
  EXPECT_ERROR_MENTIONS(read("short.txt", "1.0 a.png\n2.0\n"), "short.txt", "line 2");
}

// ---- camera.yaml and detection ----

TEST(CameraYaml, ParsesCommentsAndKeepsDefaultsForOptionalKeys) {
  // depth_scale, width, height, fx, fy, cx, cy are required (issue 15: a missing depth_scale read 7-Scenes
  // depth 5x wrong); distortion, depth_invalid and colour_registered have defaults.
  const auto dir = test::tempDir();
  writeText(dir / "camera.yaml",
            "# a camera\nwidth: 320   # pixels\nheight: 240\nfx: 300.5\nfy: 301\ncx: 159.5  # centre\ncy: 119.5\n"
            "depth_scale: 5000\n");
  const SensorConfig s = readCameraYaml((dir / "camera.yaml").string());
  EXPECT_EQ(s.camera.width, 320);
  EXPECT_EQ(s.camera.height, 240);
  EXPECT_EQ(s.camera.fx, 300.5);
  EXPECT_EQ(s.camera.fy, 301.0);
  EXPECT_EQ(s.camera.cy, 119.5);
  EXPECT_TRUE(s.camera.distortion.isZero());
  EXPECT_EQ(s.depth.scale, 5000.0);
  EXPECT_EQ(s.depth.invalid, (std::vector<std::uint16_t>{0}));
  EXPECT_TRUE(s.colour_registered);
}

TEST(CameraYaml, ReadsSharedFilesAndRoundTrips) {
  RGBDSLAM_REQUIRE_DATA(seven, "7scenes_500");
  RGBDSLAM_REQUIRE_DATA(fr1, "tum_fr1_xyz_pair");
  const SensorConfig s7 = readCameraYaml(seven + "/camera.yaml");
  EXPECT_EQ(s7.depth.scale, 1000.0);
  EXPECT_EQ(s7.depth.invalid, (std::vector<std::uint16_t>{0, 65535}));
  EXPECT_FALSE(s7.colour_registered);
  const SensorConfig s1 = readCameraYaml(fr1 + "/camera.yaml");
  EXPECT_EQ(s1.camera.distortion.k3, 1.163314);
  EXPECT_EQ(s1.camera.distortion.p1, -0.005358);

  const auto dir = test::tempDir();
  SensorConfig odd = s7;
  odd.name = "odd";
  odd.camera.cx = 1.0 / 3.0;
  odd.camera.distortion.k2 = -1e-7;
  odd.depth.scale = 6553.5;
  writeCameraYaml((dir / "c.yaml").string(), odd);
  const SensorConfig back = readCameraYaml((dir / "c.yaml").string());
  EXPECT_EQ(back.name, "odd");
  EXPECT_EQ(back.camera.cx, odd.camera.cx);
  EXPECT_EQ(back.camera.distortion.k2, -1e-7);
  EXPECT_EQ(back.depth.scale, 6553.5);
  EXPECT_EQ(back.depth.invalid, odd.depth.invalid);
  EXPECT_EQ(back.colour_registered, false);
}

TEST(CameraYaml, BadFilesNameFileAndKey) {
  const auto dir = test::tempDir();
  const std::string base = "width: 640\nheight: 480\nfx: 500\nfy: 500\ncx: 320\ncy: 240\n";  // + depth_scale
  auto read = [&](const char* name, const std::string& text) {
    writeText(dir / name, text);
    readCameraYaml((dir / name).string());
  };
  EXPECT_ERROR_MENTIONS(readCameraYaml((dir / "none.yaml").string()), "none.yaml", "missing");
  EXPECT_ERROR_MENTIONS(read("typo.yaml", base + "depth_scal: 1000\n"), "typo.yaml", "depth_scal");
  EXPECT_ERROR_MENTIONS(read("value.yaml", base + "depth_scale: lots\n"), "value.yaml", "depth_scale");
  EXPECT_ERROR_MENTIONS(read("dist.yaml", base + "distortion: [1, 2]\n"), "dist.yaml", "distortion");
  EXPECT_ERROR_MENTIONS(read("nofx.yaml", "width: 640\nheight: 480\nfy: 500\n"), "nofx.yaml", "fx");
  EXPECT_ERROR_MENTIONS(read("syntax.yaml", "width: [640\n"), "syntax.yaml");
  EXPECT_ERROR_MENTIONS(read("invalid.yaml", base + "depth_invalid: [70000]\n"), "invalid.yaml", "70000");
}

TEST(CameraYaml, ResolveCameraTakesPresetOrFile) {
  EXPECT_EQ(resolveCamera("tum_fr2").camera.fx, sensorPreset("tum_fr2").camera.fx);
  const auto dir = test::tempDir();
  writeCameraYaml((dir / "mine.yaml").string(), sensorPreset("7scenes"));
  EXPECT_EQ(resolveCamera((dir / "mine.yaml").string()).depth.scale, 1000.0);
  EXPECT_ERROR_MENTIONS(resolveCamera("kinect9"), "kinect9", "tum_fr1", "7scenes", "icl_nuim");
}

TEST(CameraYaml, DetectsFreiburgCameraFromListHeader) {
  const auto dir = test::tempDir();
  auto detect = [&](const std::string& text) {
    writeText(dir / "rgb.txt", text);
    return detectTumCamera((dir / "rgb.txt").string());
  };
  EXPECT_EQ(detect("# color images\n# file: 'rgbd_dataset_freiburg1_rpy.bag'\n1.0 a.png\n")->name, "tum_fr1");
  EXPECT_EQ(detect("# file: 'rgbd_dataset_freiburg2_desk.bag'\n")->name, "tum_fr2");
  EXPECT_EQ(detect("# file: rgbd_dataset_freiburg3_long_office_household\n")->name, "tum_fr3");
  EXPECT_FALSE(detect("# color images\n1.0 freiburg1/a.png\n").has_value());  // only comments count
  EXPECT_FALSE(detect("# freiburg\n").has_value());
}

// ---- shared datasets ----

struct SharedDataset {
  const char* folder;
  std::size_t frames;
  int width, height;
  double fx, depth_scale;
  bool colour_registered;
  bool has_ground_truth;
};

class SharedDatasets : public ::testing::TestWithParam<SharedDataset> {};

TEST_P(SharedDatasets, OpensWithoutOptionsAndLoadsPlausibleFirstFrame) {
  const SharedDataset& expected = GetParam();
  RGBDSLAM_REQUIRE_DATA(folder, expected.folder);
  const TumDataset dataset(folder);
  EXPECT_EQ(dataset.size(), expected.frames);
  EXPECT_EQ(dataset.sensorSource(), "camera.yaml");
  const SensorConfig& s = dataset.sensor();
  EXPECT_EQ(s.camera.width, expected.width);
  EXPECT_EQ(s.camera.height, expected.height);
  EXPECT_EQ(s.camera.fx, expected.fx);
  EXPECT_EQ(s.depth.scale, expected.depth_scale);
  EXPECT_EQ(s.colour_registered, expected.colour_registered);
  ASSERT_EQ(dataset.groundTruth().has_value(), expected.has_ground_truth);
  if (expected.has_ground_truth) {
    EXPECT_GE(dataset.groundTruth()->size(), 2u);
  }
  for (std::size_t i = 1; i < dataset.size(); ++i)
    EXPECT_LT(dataset.entry(i - 1).rgb_timestamp, dataset.entry(i).rgb_timestamp);

  const RgbdFrame frame = dataset.load(0);
  EXPECT_EQ(frame.index, 0);
  EXPECT_EQ(frame.timestamp, dataset.entry(0).rgb_timestamp);
  ASSERT_EQ(frame.depth.width(), expected.width);
  ASSERT_EQ(frame.colour.height(), expected.height);
  std::vector<float> valid;
  for (std::size_t k = 0; k < frame.depth.size(); ++k)
    if (validDepth(frame.depth[k])) valid.push_back(frame.depth[k]);
  EXPECT_GT(valid.size(), frame.depth.size() / 3) << "too few valid depths";
  std::nth_element(valid.begin(), valid.begin() + valid.size() / 2, valid.end());
  const float median = valid[valid.size() / 2];
  EXPECT_GT(median, 0.3f);  // indoor scenes: between 30 cm and 8 m
  EXPECT_LT(median, 8.0f);
  EXPECT_LT(*std::max_element(valid.begin(), valid.end()), 20.0f);
  // Colour is not constant (decoded, not blank).
  EXPECT_FALSE(frame.colour[0] == frame.colour[frame.colour.size() / 2] &&
               frame.colour[0] == frame.colour[frame.colour.size() - 1]);
}

INSTANTIATE_TEST_SUITE_P(
    Io, SharedDatasets,
    ::testing::Values(SharedDataset{"tum_fr1_rpy_100", 100, 640, 480, 517.306408, 5000, true, true},
                      // rgb.txt lists 500 frames (its associations.txt a stale 503, ignored).
                      SharedDataset{"7scenes_500", 500, 640, 480, 585.0, 1000, false, true},
                      SharedDataset{"tum_fr3_cabinet_kf58", 58, 640, 480, 535.4, 5000, true, true},
                      SharedDataset{"tum_fr1_360_5f", 5, 640, 480, 517.306408, 5000, true, true},
                      SharedDataset{"tum_fr1_xyz_pair", 2, 640, 480, 517.306408, 5000, true, true},
                      SharedDataset{"3dmatch_nvblox_5f", 5, 640, 480, 570.342205, 1000, true, true},
                      SharedDataset{"replica_office0_4f", 4, 1200, 680, 600.0, 6553.5, true, true}),
    [](const auto& param_info) { return std::string(param_info.param.folder); });

TEST(TumDataset, AssociatesRgbWithDepthWhenNoAssociationsFile) {
  RGBDSLAM_REQUIRE_DATA(folder, "tum_fr1_rpy_100");
  const TumDataset dataset(folder);
  // First and last pairs as associate.py prints them for this folder.
  EXPECT_EQ(dataset.entry(0).rgb_timestamp, 1305031229.528748);
  EXPECT_EQ(dataset.entry(0).depth_timestamp, 1305031229.528784);
  EXPECT_EQ(dataset.entry(99).depth_timestamp, 1305031232.834645);
  EXPECT_EQ(fs::path(dataset.entry(0).depth_path), fs::path(folder) / "depth/1305031229.528784.png");
}

TEST(TumDataset, StaleAssociationsDoNotOverrideTheLists) {
  // 7scenes_500/associations.txt names frame-000500..502.color.jpg, which neither rgb.txt nor rgb/ holds:
  // the lists win, so every frame of the sequence is loadable.
  RGBDSLAM_REQUIRE_DATA(folder, "7scenes_500");
  const TumDataset dataset(folder);
  ASSERT_EQ(dataset.size(), 500u);
  for (std::size_t i = 0; i < dataset.size(); ++i) EXPECT_TRUE(fs::exists(dataset.entry(i).rgb_path)) << i;
  EXPECT_NO_THROW(dataset.load(499));
}

TEST(TumDataset, DetectsCameraFromHeaderAndHonoursOverride) {
  RGBDSLAM_REQUIRE_DATA(source, "tum_fr1_xyz_pair");
  const fs::path dir = makeSmallDataset(source, /*with_camera_yaml=*/false);
  const TumDataset detected(dir.string());
  EXPECT_EQ(detected.sensor().name, "tum_fr1");
  EXPECT_EQ(detected.sensorSource(), "preset tum_fr1 (from rgb.txt header)");
  EXPECT_EQ(detected.size(), 2u);
  EXPECT_FALSE(detected.groundTruth().has_value());

  const TumDataset overridden(dir.string(), DatasetOptions{"tum_fr3"});
  EXPECT_EQ(overridden.sensor().camera.fx, 535.4);
  EXPECT_EQ(overridden.sensorSource(), "--camera tum_fr3");

  // Without a camera.yaml and without a freiburg header the user must say which camera.
  writeText(dir / "rgb.txt", "1305031102.175304 rgb/1305031102.175304.png\n1305031102.275326 rgb/1305031102.275326.png\n");
  writeText(dir / "depth.txt", "1305031102.160407 depth/1305031102.160407.png\n1305031102.262886 depth/1305031102.262886.png\n");
  EXPECT_ERROR_MENTIONS(TumDataset(dir.string()), dir.string(), "--camera");
  // A camera.yaml in the folder is used, and --camera still wins over it.
  writeCameraYaml((dir / "camera.yaml").string(), sensorPreset("tum_fr2"));
  EXPECT_EQ(TumDataset(dir.string()).sensor().camera.fx, sensorPreset("tum_fr2").camera.fx);
  EXPECT_EQ(TumDataset(dir.string(), DatasetOptions{"tum_fr1"}).sensor().camera.fx, sensorPreset("tum_fr1").camera.fx);
}

TEST(TumDataset, BadFoldersAndListsNameTheFile) {
  RGBDSLAM_REQUIRE_DATA(source, "tum_fr1_xyz_pair");
  const fs::path dir = makeSmallDataset(source);
  const std::string rgb_txt = readText(dir / "rgb.txt"), depth_txt = readText(dir / "depth.txt");
  ASSERT_NO_THROW(TumDataset{dir.string()});

  EXPECT_ERROR_MENTIONS(TumDataset((dir / "nowhere").string()), "nowhere", "does not exist");
  fs::remove(dir / "depth.txt");
  EXPECT_ERROR_MENTIONS(TumDataset(dir.string()), "depth.txt", "missing");
  writeText(dir / "depth.txt", "# depth maps\n# timestamp filename\n");
  EXPECT_ERROR_MENTIONS(TumDataset(dir.string()), "depth.txt", "no entries");
  writeText(dir / "depth.txt", "# depth\n2.0 depth/a.png\n1.0 depth/b.png\n");
  EXPECT_ERROR_MENTIONS(TumDataset(dir.string()), "depth.txt", "line 3");
  // Depth stamps one second later: nothing within 20 ms.
  writeText(dir / "depth.txt", "1305031103.160407 depth/1305031102.160407.png\n1305031103.262886 depth/1305031102.262886.png\n");
  EXPECT_ERROR_MENTIONS(TumDataset(dir.string()), "rgb.txt", "depth.txt", "no matching timestamps");
  // A 1 s window from the options: greedy by difference takes (rgb 2, depth 1) at 0.885 s first,
  // which leaves rgb 1 and depth 2 (1.088 s apart) unmatched -- one frame, as associate.py gives.
  const TumDataset wide(dir.string(), DatasetOptions{"", 1.0});
  ASSERT_EQ(wide.size(), 1u);
  EXPECT_EQ(wide.entry(0).rgb_timestamp, 1305031102.275326);
  EXPECT_EQ(wide.entry(0).depth_timestamp, 1305031103.160407);
  writeText(dir / "depth.txt", depth_txt);

  // With both lists present associations.txt is ignored; without them it is used, and a malformed line
  // is reported with its number.
  writeText(dir / "associations.txt", "1305031102.175304 rgb/1305031102.175304.png 1305031102.160407 depth/1305031102.160407.png\n");
  EXPECT_EQ(TumDataset(dir.string()).size(), 2u);
  fs::rename(dir / "rgb.txt", dir / "rgb.txt.aside");
  EXPECT_EQ(TumDataset(dir.string()).size(), 1u);
  writeText(dir / "associations.txt", "1305031102.175304 rgb/1305031102.175304.png 1305031102.160407 depth/1305031102.160407.png\n"
                                      "1305031102.275326 rgb/1305031102.275326.png 1305031102.262886\n");
  EXPECT_ERROR_MENTIONS(TumDataset(dir.string()), "associations.txt", "line 2");
  writeText(dir / "associations.txt", "# nothing\n");
  EXPECT_ERROR_MENTIONS(TumDataset(dir.string()), "associations.txt", "no entries");
  fs::remove(dir / "associations.txt");
  fs::rename(dir / "rgb.txt.aside", dir / "rgb.txt");

  writeText(dir / "camera.yaml", "width: 640\n");
  EXPECT_ERROR_MENTIONS(TumDataset(dir.string()), "camera.yaml");
}

TEST(TumDataset, BadImagesNameTheImageFile) {
  RGBDSLAM_REQUIRE_DATA(source, "tum_fr1_xyz_pair");
  const fs::path dir = makeSmallDataset(source);
  const TumDataset dataset(dir.string());
  ASSERT_EQ(dataset.size(), 2u);
  ASSERT_NO_THROW(dataset.load(1));
  const std::string depth0 = dataset.entry(0).depth_path, rgb0 = dataset.entry(0).rgb_path;
  const std::string depth_bytes = readFileBytes(depth0), rgb_bytes = readFileBytes(rgb0);
  const std::string depth_name = fs::path(depth0).filename().string(), rgb_name = fs::path(rgb0).filename().string();

  fs::remove(depth0);
  EXPECT_ERROR_MENTIONS(dataset.load(0), depth_name, "missing");
  writeFileAtomic(depth0, depth_bytes.substr(0, depth_bytes.size() / 2));
  EXPECT_ERROR_MENTIONS(dataset.load(0), depth_name, "truncated");
  writeFileAtomic(depth0, "\x89PNG\r\n\x1a\n" + std::string(200, 'x'));
  EXPECT_ERROR_MENTIONS(dataset.load(0), depth_name);
  writeFileAtomic(depth0, rgb_bytes);  // an 8-bit colour PNG where depth should be
  EXPECT_ERROR_MENTIONS(dataset.load(0), depth_name, "16-bit");
  writeDepth(depth0, DepthImage(320, 240, 1.0f), 5000.0);
  EXPECT_ERROR_MENTIONS(dataset.load(0), depth_name, "320x240", "640x480");
  writeFileAtomic(depth0, depth_bytes);
  EXPECT_NO_THROW(dataset.load(0));

  fs::remove(rgb0);
  EXPECT_ERROR_MENTIONS(dataset.load(0), rgb_name, "missing");
  writeFileAtomic(rgb0, rgb_bytes.substr(0, rgb_bytes.size() / 2));
  EXPECT_ERROR_MENTIONS(dataset.load(0), rgb_name, "truncated");
  writeColour(rgb0, ColourImage(640, 479));
  EXPECT_ERROR_MENTIONS(dataset.load(0), rgb_name, "640x479");
  EXPECT_ERROR_MENTIONS(dataset.load(2), dir.string(), "frame 2");
  // Frame 1 is untouched: a caller that skips bad frames (skip_bad_frames) can go on with it.
  EXPECT_NO_THROW(dataset.load(1));
}
