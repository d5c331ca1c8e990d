// camera.yaml (the format of every /work/shared/data/*/camera.yaml), the --camera argument, and the
// freiburg camera named in TUM list headers.
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <regex>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/dataset.h"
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
  const std::string text = readFileBytes(path);
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    fail("camera file '{}' is not valid YAML: {}", path, e.what());
  }
  if (!root.IsMap()) fail("camera file '{}' must be a map of 'key: value' lines", path);

  SensorConfig s = defaults;
  PinholeCamera& c = s.camera;
  for (const auto& item : root) {
    const std::string key = get<std::string>(item.first, path, "(a key)");
    const YAML::Node& value = item.second;
    if (key == "name") s.name = get<std::string>(value, path, key);
    else if (key == "width") c.width = get<int>(value, path, key);
    else if (key == "height") c.height = get<int>(value, path, key);
    else if (key == "fx") c.fx = get<double>(value, path, key);
    else if (key == "fy") c.fy = get<double>(value, path, key);
    else if (key == "cx") c.cx = get<double>(value, path, key);
    else if (key == "cy") c.cy = get<double>(value, path, key);
    else if (key == "distortion") {
      const auto d = get<std::vector<double>>(value, path, key);
      if (d.size() != 5) fail("camera file '{}': distortion needs 5 values [k1, k2, p1, p2, k3], got {}", path, d.size());
      c.distortion = {d[0], d[1], d[2], d[3], d[4]};
    } else if (key == "depth_scale") s.depth.scale = get<double>(value, path, key);
    else if (key == "depth_invalid") {
      s.depth.invalid.clear();
      for (int raw : get<std::vector<int>>(value, path, key)) {
        if (raw < 0 || raw > 65535) fail("camera file '{}': depth_invalid value {} is not 16-bit", path, raw);
        s.depth.invalid.push_back(static_cast<std::uint16_t>(raw));
      }
    } else if (key == "colour_registered") s.colour_registered = get<bool>(value, path, key);
    else
      fail("camera file '{}': unknown key '{}' (known: name width height fx fy cx cy distortion depth_scale "
           "depth_invalid colour_registered)", path, key);
  }
  if (!c.valid())
    fail("camera file '{}': width, height, fx and fy must all be given and positive (got {}x{}, fx {}, fy {})", path,
         c.width, c.height, c.fx, c.fy);
  if (!(s.depth.scale > 0)) fail("camera file '{}': depth_scale must be positive, got {}", path, s.depth.scale);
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
  std::error_code ec;
  if (std::filesystem::is_regular_file(preset_or_file, ec)) return readCameraYaml(preset_or_file);
  fail("--camera '{}' is neither a preset ({}) nor an existing camera.yaml file", preset_or_file, joined(presets));
}

std::optional<SensorConfig> detectTumCamera(const std::string& list_path) {
  std::ifstream in(list_path);
  if (!in) fail("cannot open list file '{}'", list_path);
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
