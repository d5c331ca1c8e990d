// The configuration's single key table: every key documented, every documented key parses to its documented
// default, every option struct field that matters settable, and bad values refused with the key named.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <fstream>
#include <map>
#include <regex>
#include <sstream>

#include "rgbdslam/core/error.h"
#include "rgbdslam/pipeline/config.h"

namespace rgbdslam {
namespace {

/// key -> default cell of each table row of docs/configuration.md ("| `key` | `default` | flag | meaning |").
std::map<std::string, std::string> documentedKeys() {
  std::ifstream in(std::string(RGBDSLAM_SOURCE_DIR) + "/docs/configuration.md");
  EXPECT_TRUE(in.good());
  std::map<std::string, std::string> keys;
  const std::regex row(R"(^\| `([a-z0-9_.]+)` \| ([^|]*) \|)");
  std::string line;
  while (std::getline(in, line)) {
    std::smatch m;
    if (!std::regex_search(line, m, row)) continue;
    std::string value = m[2].str();
    while (!value.empty() && value.back() == ' ') value.pop_back();
    if (value.size() >= 2 && value.front() == '`' && value.back() == '`') value = value.substr(1, value.size() - 2);
    EXPECT_FALSE(keys.count(m[1].str())) << m[1].str() << " documented twice";
    keys[m[1].str()] = value;
  }
  return keys;
}

const nlohmann::json& at(const nlohmann::json& j, const std::string& dotted) {
  const nlohmann::json* node = &j;
  std::stringstream ss(dotted);
  std::string part;
  while (std::getline(ss, part, '.')) node = &node->at(part);
  return *node;
}

/// A YAML document setting one dotted key to a YAML value.
std::string yamlFor(const std::string& dotted, const std::string& value) {
  std::vector<std::string> parts;
  std::stringstream ss(dotted);
  std::string part;
  while (std::getline(ss, part, '.')) parts.push_back(part);
  std::string out, indent;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    out += indent + parts[i] + ":" + (i + 1 == parts.size() ? " " + value : "") + "\n";
    indent += "  ";
  }
  return out;
}

bool sameValue(const nlohmann::json& a, const nlohmann::json& b) {
  if (a.is_number() && b.is_number()) {
    const double x = a.get<double>(), y = b.get<double>();
    return std::abs(x - y) <= 1e-6 * std::max(1.0, std::abs(x));
  }
  if (a.is_array() && b.is_array()) {
    if (a.size() != b.size()) return false;
    for (std::size_t i = 0; i < a.size(); ++i)
      if (!sameValue(a[i], b[i])) return false;
    return true;
  }
  return a == b;
}

TEST(Config, EveryKeyIsDocumentedAndEveryDocumentedKeyExists) {
  const auto documented = documentedKeys();
  const auto keys = configKeys();
  ASSERT_GT(keys.size(), 150u);
  for (const auto& key : keys) EXPECT_TRUE(documented.count(key)) << key << " is not in docs/configuration.md";
  for (const auto& [key, value] : documented)
    EXPECT_NE(std::find(keys.begin(), keys.end(), key), keys.end()) << key << " is documented but not a key";
}

TEST(Config, EveryDocumentedDefaultParsesAndIsTheDefault) {
  const nlohmann::json defaults = configToJson(RunOptions{});
  for (const auto& [key, value] : documentedKeys()) {
    SCOPED_TRACE(key + " = " + value);
    RunOptions o;
    ASSERT_NO_THROW(applyYamlConfig(yamlFor(key, value), "doc", o));
    const nlohmann::json parsed = configToJson(o);
    EXPECT_TRUE(sameValue(at(parsed, key), at(defaults, key)))
        << "documented default " << value << ", actual " << at(defaults, key).dump();
  }
}

TEST(Config, FieldsOnceUnsettableAreSet) {
  RunOptions o;
  applyYamlConfig(
      "backend:\n  odometry_sigma_floor_translation: 0.004\n  odometry_sigma_floor_rotation_deg: 0.2\n"
      "  max_outlier_rounds: 3\n  loop_sigma_floor_translation: 0.02\n  cloud_min_depth: 0.3\n"
      "tracker:\n  icp: {photometric_huber: 0.1, photometric_levels: 1, level_strides: [2, 1, 1]}\n"
      "  registration: {min_inliers: 40, gicp_epsilon: 0.01, min_rotation_step_deg: 0.01}\n"
      "  grid: {distance_map: {tile_rows: 32, parallel: false}}\n",
      "t.yaml", o);
  EXPECT_DOUBLE_EQ(o.backend.odometry_sigma_floor_translation, 0.004);
  EXPECT_DOUBLE_EQ(o.backend.odometry_sigma_floor_rotation_deg, 0.2);
  EXPECT_EQ(o.backend.optimizer.max_outlier_rounds, 3);
  EXPECT_DOUBLE_EQ(o.backend.loop_sigma_floor_translation, 0.02);
  EXPECT_FLOAT_EQ(o.backend.cloud.min_depth, 0.3f);
  EXPECT_FLOAT_EQ(o.tracker.icp.photometric_huber, 0.1f);
  EXPECT_EQ(o.tracker.icp.photometric_levels, 1);
  EXPECT_EQ(o.tracker.icp.level_strides, (std::vector<int>{2, 1, 1}));
  EXPECT_EQ(o.tracker.registration.min_inliers, 40);
  EXPECT_DOUBLE_EQ(o.tracker.registration.gicp_epsilon, 0.01);
  EXPECT_NEAR(o.tracker.registration.min_rotation_step, 0.01 * M_PI / 180, 1e-15);
  EXPECT_EQ(o.tracker.grid.distance_map.tile_rows, 32);
  EXPECT_FALSE(o.tracker.grid.distance_map.parallel);
  // JSON round trip through the same table.
  RunOptions back;
  configFromJson(configToJson(o), back);
  EXPECT_EQ(configToJson(back), configToJson(o));
}

std::string errorOf(const std::string& yaml) {
  RunOptions o;
  try {
    applyYamlConfig(yaml, "bad.yaml", o);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Config, NonFiniteNumbersAreRefusedNamingTheKey) {  // class 2
  for (const char* v : {".inf", "-.inf", ".nan", ".NaN"}) {
    const std::string e = errorOf(std::string("tracker:\n  icp:\n    max_distance: ") + v + "\n");
    EXPECT_NE(e.find("bad.yaml"), std::string::npos) << e;
    EXPECT_NE(e.find("tracker.icp.max_distance"), std::string::npos) << e;
    EXPECT_NE(e.find("finite"), std::string::npos) << e;
  }
  EXPECT_NE(errorOf("rpe_delta: .nan\n").find("rpe_delta"), std::string::npos);
}

TEST(Config, ImpossibleValuesAreRefused) {  // classes 1-3
  EXPECT_NE(errorOf("rpe_delta: 0\n").find("rpe_delta"), std::string::npos);
  EXPECT_NE(errorOf("rpe_delta: -1\n").find("rpe_delta"), std::string::npos);
  EXPECT_NE(errorOf("tracker: {mapping: {voxel_size: 0.000001}}\n").find("voxel_size"), std::string::npos);
  EXPECT_NE(errorOf("tracker: {landmarks: {seed: -1}}\n").find("tracker.landmarks.seed"), std::string::npos);
  EXPECT_NE(errorOf("synthetic: {frames: 1000000000}\n").find("synthetic.frames"), std::string::npos);
  EXPECT_NE(errorOf("synthetic: {frames: 0}\n").find("synthetic.frames"), std::string::npos);
  EXPECT_NE(errorOf("max_frames: -1\n").find("max_frames"), std::string::npos);
  EXPECT_NE(errorOf("max_frames: 99999999999\n").find("max_frames"), std::string::npos);
  EXPECT_NE(errorOf("tracker: {grid: {translation_steps: [1000, 1000, 1000]}}\n").find("hypotheses"),
            std::string::npos);
  EXPECT_NE(errorOf("tracker: {grid: {translation_steps: [5, 5]}}\n").find("3 values"), std::string::npos);
  EXPECT_NE(errorOf("backend: {queue_capacity: 0}\n").find("queue_capacity"), std::string::npos);
  EXPECT_NE(errorOf("backend: {thread_nice: 20}\n").find("thread_nice"), std::string::npos);
  EXPECT_NE(errorOf("tracker: {registration: {search_overlap: -1}}\n").find("search_overlap"), std::string::npos);
  EXPECT_NE(errorOf("tracker: {robust: {features: {max_features: 1}}}\n").find("max_features"), std::string::npos);
  EXPECT_NE(errorOf("tracker: {mask: {reference_gaps: []}}\n").find("reference_gaps"), std::string::npos);
}

TEST(Config, DuplicateKeysAreAnError) {  // class 3: yaml-cpp keeps both, the last silently won
  const std::string e = errorOf("max_frames: 5\nmax_frames: 7\n");
  EXPECT_NE(e.find("twice"), std::string::npos) << e;
  EXPECT_NE(e.find("max_frames"), std::string::npos) << e;
  EXPECT_NE(errorOf("tracker:\n  icp:\n    min_inliers: 10\n    min_inliers: 20\n").find("tracker.icp.min_inliers"),
            std::string::npos);
}

TEST(Config, UnknownKeyWithControlBytesIsShownEscaped) {  // class 6: a BOM must be visible
  const std::string e = errorOf("\xef\xbb\xbfmax_frames: 5\nm\xc3\xa4x_frames: 3\n");
  EXPECT_NE(e.find("m\\xc3\\xa4x_frames"), std::string::npos) << e;
  EXPECT_EQ(e.find("\xc3"), std::string::npos) << e;
}

TEST(Config, ValidateCatchesWhatFlagsSet) {  // class 3: the flag path is checked like the YAML path
  RunOptions o;
  o.max_frames = -1;
  EXPECT_THROW(validate(o), Error);
  o = RunOptions{};
  o.synthetic_frames = 2'000'000'000;
  EXPECT_THROW(validate(o), Error);
  EXPECT_NO_THROW(validate(RunOptions{}));
}

TEST(Config, StringValuesMustBeText) {  // found by fuzz_config: bytes that are not UTF-8 did not round-trip
  const std::string e = errorOf("dataset: synthetic:poster\xff\xff\n");
  EXPECT_NE(e.find("'dataset' must be UTF-8 text"), std::string::npos) << e;
  EXPECT_NE(e.find("\\xff"), std::string::npos) << e;
  EXPECT_NE(errorOf("out: \"a\\tb\"\n").find("'out' must be UTF-8 text"), std::string::npos);
  EXPECT_NE(errorOf("out: \"\xc0\xaf\"\n").find("must be UTF-8 text"), std::string::npos);  // overlong '/'
  RunOptions o;
  applyYamlConfig("out: \"r\xc3\xa9sultats/\xe2\x82\xac\"\n", "utf8.yaml", o);  // real UTF-8 is fine
  EXPECT_EQ(o.out, "r\xc3\xa9sultats/\xe2\x82\xac");
  RunOptions back;
  applyYamlConfig(configToYaml(o), "printed", back);
  EXPECT_EQ(back.out, o.out);
}

}  // namespace
}  // namespace rgbdslam
