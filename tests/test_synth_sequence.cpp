// writeSequence: a TUM-layout folder that TumDataset reads back to exactly what the generator rendered.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/synth/generator.h"
#include "test_util.h"

namespace rgbdslam::synth {
namespace {

namespace fs = std::filesystem;

TEST(SynthSequence, WrittenSequenceReadsBackAsRendered) {
  const fs::path dir = test::tempDir() / "seq";  // does not exist yet: writeSequence creates it
  SynthOptions o;
  o.scene = "room";
  o.trajectory = "loop";
  o.frames = 6;
  o.seed = 3;
  o.noise = "kinect";
  writeSequence(o, dir.string());
  for (const char* name : {"rgb.txt", "depth.txt", "associations.txt", "groundtruth.txt", "camera.yaml"})
    EXPECT_TRUE(fs::is_regular_file(dir / name)) << name;
  for (const auto& entry : fs::recursive_directory_iterator(dir))
    EXPECT_NE(entry.path().extension(), ".tmp") << entry.path();

  const Generator g(o);
  const TumDataset dataset(dir.string());
  ASSERT_EQ(dataset.size(), 6u);
  EXPECT_EQ(dataset.sensor().camera.fx, 525.0);
  EXPECT_EQ(dataset.sensor().camera.width, 640);
  EXPECT_EQ(dataset.sensor().depth.scale, 5000.0);
  EXPECT_TRUE(dataset.sensor().camera.distortion.isZero());
  ASSERT_TRUE(dataset.groundTruth().has_value());
  ASSERT_EQ(dataset.groundTruth()->size(), 6u);
  for (std::size_t k = 0; k < 6; ++k) {
    const auto& read = (*dataset.groundTruth())[k];
    EXPECT_NEAR(read.timestamp, g.groundTruth()[k].timestamp, 1e-9);
    EXPECT_TRUE(read.T_world_cam.isApprox(g.groundTruth()[k].T_world_cam, 1e-7)) << k;

    const RgbdFrame loaded = dataset.load(k), rendered = g.render(static_cast<int>(k));
    EXPECT_NEAR(loaded.timestamp, rendered.timestamp, 1e-9);
    ASSERT_EQ(loaded.colour.size(), rendered.colour.size());
    ASSERT_EQ(loaded.depth.size(), rendered.depth.size());
    std::size_t colour_mismatch = 0, depth_mismatch = 0;
    for (std::size_t i = 0; i < rendered.colour.size(); ++i) colour_mismatch += !(loaded.colour[i] == rendered.colour[i]);
    for (std::size_t i = 0; i < rendered.depth.size(); ++i) {
      const float a = loaded.depth[i], b = rendered.depth[i];
      // 16-bit PNG at 5000 per metre: within half a unit (0.1 mm); validity preserved.
      if (validDepth(a) != validDepth(b) || std::abs(a - b) > 0.5f / 5000.0f + 1e-6f) ++depth_mismatch;
    }
    EXPECT_EQ(colour_mismatch, 0u) << k;
    EXPECT_EQ(depth_mismatch, 0u) << k;
  }
  // The loop's closure survives the round trip through groundtruth.txt.
  EXPECT_TRUE(dataset.groundTruth()->back().T_world_cam.isApprox(dataset.groundTruth()->front().T_world_cam, 1e-8));
}

TEST(SynthSequence, FailsClearlyWhenTheFolderCannotBeCreated) {
  const fs::path file = test::tempDir() / "not_a_folder";
  std::ofstream(file) << "x";
  SynthOptions o;
  o.frames = 1;
  try {
    writeSequence(o, file.string());
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("not_a_folder"), std::string::npos) << e.what();
  }
  o.scene = "moon";
  EXPECT_THROW(writeSequence(o, (test::tempDir() / "never").string()), Error);
  EXPECT_FALSE(fs::exists(test::tempDir() / "never"));
}

}  // namespace
}  // namespace rgbdslam::synth
