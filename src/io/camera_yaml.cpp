// camera.yaml (the format of every /work/shared/data/*/camera.yaml), the --camera argument, and the
// freiburg camera named in TUM list headers.
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <set>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <regex>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/io/image_io.h"

namespace rgbdslam {
namespace {

template <class T>
T get(const YAML::Node& node, const std::string& path, const std::string& key) {
  try {
    return node.as<T>();
  } catch (const YAML::Exception&) {
    fail("camera file '{}': key '{}' (line {}) has an invalid value", path, key, node.Mark().line + 1);
  }
}

std::string joined(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

}  // namespace

SensorConfig readCameraYaml(const std::string& path, const SensorConfig& defaults) {
  const std::string text = readTextFile(path, "camera file", 1 << 20);
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    fail("camera file '{}' is not valid YAML: {}", path, e.what());
  }
  if (!root.IsMap()) fail("camera file '{}' must be a map of 'key: value' lines", path);

  SensorConfig s = defaults;
  PinholeCamera& c = s.camera;
  std::set<std::string> seen;
  auto number = [&](const YAML::Node& value, const std::string& key) {
    const double v = get<double>(value, path, key);
    if (!std::isfinite(v))
      fail("camera file '{}': {} must be a finite number (line {}: '{}')", path, key, value.Mark().line + 1,
           printable(value.Scalar()));
    return v;
  };
  for (const auto& item : root) {
    const std::string key = get<std::string>(item.first, path, "(a key)");
    const YAML::Node& value = item.second;
    if (!seen.insert(key).second)
      fail("camera file '{}': key '{}' is given twice (line {})", path, printable(key), item.first.Mark().line + 1);
    if (key == "name") s.name = get<std::string>(value, path, key);
    else if (key == "width") c.width = get<int>(value, path, key);
    else if (key == "height") c.height = get<int>(value, path, key);
    else if (key == "fx") c.fx = number(value, key);
    else if (key == "fy") c.fy = number(value, key);
    else if (key == "cx") c.cx = number(value, key);
    else if (key == "cy") c.cy = number(value, key);
    else if (key == "distortion") {
      if (!value.IsSequence() || value.size() != 5)
        fail("camera file '{}': distortion needs 5 values [k1, k2, p1, p2, k3], got {}", path,
             value.IsSequence() ? std::to_string(value.size()) : "'" + printable(value.Scalar()) + "'");
      std::array<double, 5> d{};
      for (std::size_t i = 0; i < 5; ++i) {
        d[i] = number(value[i], "distortion");
        if (std::abs(d[i]) > 1e4)
          fail("camera file '{}': distortion coefficient {} is {}, not a lens (|k| <= 1e4)", path, i + 1, d[i]);
      }
      c.distortion = {d[0], d[1], d[2], d[3], d[4]};
    } else if (key == "depth_scale") s.depth.scale = number(value, key);
    else if (key == "depth_invalid") {
      s.depth.invalid.clear();
      for (int raw : get<std::vector<int>>(value, path, key)) {
        if (raw < 0 || raw > 65535) fail("camera file '{}': depth_invalid value {} is not 16-bit", path, raw);
        s.depth.invalid.push_back(static_cast<std::uint16_t>(raw));
      }
    } else if (key == "colour_registered") s.colour_registered = get<bool>(value, path, key);
    else
      fail("camera file '{}': unknown key '{}' (known: name width height fx fy cx cy distortion depth_scale "
           "depth_invalid colour_registered)", path, printable(key));
  }
  // Nothing that decides the geometry or the depth units is defaulted: a missing depth_scale would read
  // 7-Scenes depth (1000 per metre) 5x too near.
  for (const char* key : {"width", "height", "fx", "fy", "cx", "cy", "depth_scale"})
    if (!seen.count(key))
      fail("camera file '{}': '{}' is missing{}", path, key,
           std::string(key) == "depth_scale"
               ? " (raw depth units per metre: 5000 for TUM, 1000 for 7-Scenes and most Kinect v2 / RealSense data)"
               : "");
  validateSensor(s, "camera file '" + path + "'");
  return s;
}

void writeCameraYaml(const std::string& path, const SensorConfig& sensor) {
  const PinholeCamera& c = sensor.camera;
  const Distortion& d = c.distortion;
  std::string invalid;
  for (auto raw : sensor.depth.invalid) invalid += (invalid.empty() ? "" : ", ") + std::to_string(raw);
  // fmt's "{}" prints the shortest text that reads back to the same double.
  const std::string text = fmt::format(
      "# rgbdslam camera file\nname: \"{}\"\nwidth: {}\nheight: {}\nfx: {}\nfy: {}\ncx: {}\ncy: {}\n"
      "distortion: [{}, {}, {}, {}, {}]  # k1 k2 p1 p2 k3\ndepth_scale: {}  # raw depth units per metre\n"
      "depth_invalid: [{}]\ncolour_registered: {}\n",
      sensor.name, c.width, c.height, c.fx, c.fy, c.cx, c.cy, d.k1, d.k2, d.p1, d.p2, d.k3, sensor.depth.scale,
      invalid, sensor.colour_registered ? "true" : "false");
  writeFileAtomic(path, text);
}

SensorConfig resolveCamera(const std::string& preset_or_file) {
  const auto presets = sensorPresetNames();
  if (std::find(presets.begin(), presets.end(), preset_or_file) != presets.end()) return sensorPreset(preset_or_file);
  const std::string problem = pathProblem(preset_or_file);
  if (problem.empty()) return readCameraYaml(preset_or_file);
  fail("--camera '{}' is not a preset ({}), and as a camera.yaml file it {}", printable(preset_or_file),
       joined(presets), problem);
}

std::optional<SensorConfig> detectTumCamera(const std::string& list_path) {
  std::istringstream in(readTextFile(list_path, "list file"));
  // TUM lists start with "# file: 'rgbd_dataset_freiburg1_rpy.bag'"; only comment lines are searched.
  static const std::regex freiburg("freiburg([123])");
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] != '#') continue;
    std::smatch m;
    if (std::regex_search(line, m, freiburg)) return sensorPreset("tum_fr" + m[1].str());
  }
  return std::nullopt;
}

}  // namespace rgbdslam
