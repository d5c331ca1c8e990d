// TUM RGB-D sequence folders. List parsing and association follow the benchmark's associate.py
// (https://cvg.cit.tum.de/data/datasets/rgbd-dataset/tools): read_file_list and associate().
#include "rgbdslam/io/dataset.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <numeric>
#include <tuple>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/file_io.h"
#include "rgbdslam/io/image_io.h"

namespace rgbdslam {
namespace {

namespace fs = std::filesystem;

/// read_file_list: ',' and '\t' count as spaces, lines starting with '#' are comments. Empty result
/// for a comment or blank line.
std::vector<std::string> splitFields(const std::string& line) {
  std::vector<std::string> fields;
  if (!line.empty() && line[0] == '#') return fields;
  std::string field;
  for (char ch : line) {
    if (ch == ',' || std::isspace(static_cast<unsigned char>(ch))) {
      if (!field.empty()) fields.push_back(std::move(field));
      field.clear();
    } else {
      field += ch;
    }
  }
  if (!field.empty()) fields.push_back(std::move(field));
  return fields;
}

double parseStamp(const std::string& field, const std::string& path, int line_number) {
  double value = 0.0;
  const auto [end, ec] = std::from_chars(field.data(), field.data() + field.size(), value);
  if (ec != std::errc() || end != field.data() + field.size() || !std::isfinite(value))
    fail("'{}' line {}: '{}' is not a timestamp", path, line_number, printable(field));
  return value;
}

/// The whole list (bounded, BOM dropped, binary content refused; messages say what is wrong with the path).
std::istringstream openList(const std::string& path) { return std::istringstream(readTextFile(path, "list file")); }

/// Whether something is at `path` at all (a symlink loop or a folder counts: reading it then says what it is).
bool present(const std::string& path) {
  std::error_code ec;
  return fs::exists(fs::symlink_status(path, ec));
}

void checkOrder(double stamp, double previous, bool first, const std::string& path, int line_number) {
  if (!first && !(stamp > previous))
    fail("'{}' line {}: timestamp {:.6f} is not after the previous one ({:.6f}); lists must be sorted by time",
         path, line_number, stamp, previous);
}

/// associations.txt: "t_rgb rgb_path t_depth depth_path" per line, sorted by t_rgb.
std::vector<FramePair> readAssociations(const std::string& path) {
  std::istringstream in = openList(path);
  std::vector<FramePair> pairs;
  std::string line;
  for (int line_number = 1; std::getline(in, line); ++line_number) {
    const auto fields = splitFields(line);
    if (fields.empty()) continue;
    if (fields.size() != 4)
      fail("'{}' line {}: expected 't_rgb rgb_path t_depth depth_path', got {} field(s)", path, line_number,
           fields.size());
    FramePair p{parseStamp(fields[0], path, line_number), fields[1], parseStamp(fields[2], path, line_number),
                fields[3]};
    checkOrder(p.rgb_timestamp, pairs.empty() ? 0.0 : pairs.back().rgb_timestamp, pairs.empty(), path, line_number);
    pairs.push_back(std::move(p));
  }
  if (pairs.empty()) fail("association file '{}' has no entries", path);
  return pairs;
}

}  // namespace

std::vector<ListEntry> readListFile(const std::string& path) {
  std::istringstream in = openList(path);
  std::vector<ListEntry> entries;
  std::string line;
  for (int line_number = 1; std::getline(in, line); ++line_number) {
    const auto fields = splitFields(line);
    if (fields.empty()) continue;
    // associate.py silently drops one-field lines; a damaged list deserves an error instead.
    if (fields.size() < 2)
      fail("'{}' line {}: expected 'timestamp path', got '{}'", path, line_number, printable(line));
    ListEntry e{parseStamp(fields[0], path, line_number), fields[1]};
    checkOrder(e.timestamp, entries.empty() ? 0.0 : entries.back().timestamp, entries.empty(), path, line_number);
    entries.push_back(std::move(e));
  }
  if (entries.empty()) fail("list file '{}' has no entries", path);
  return entries;
}

std::vector<std::pair<std::size_t, std::size_t>> associateStamps(const std::vector<double>& a,
                                                                   const std::vector<double>& b, double offset,
                                                                   double max_difference) {
  struct Candidate {
    double diff;
    std::size_t i, j;
  };
  // Candidates exactly as associate.py: |a - (b + offset)| < max_difference. b is searched through a
  // sorted index with a generous window; the exact test decides.
  std::vector<std::size_t> b_sorted(b.size());
  std::iota(b_sorted.begin(), b_sorted.end(), std::size_t{0});
  std::sort(b_sorted.begin(), b_sorted.end(), [&](std::size_t x, std::size_t y) { return b[x] < b[y]; });
  std::vector<Candidate> candidates;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double centre = a[i] - offset, window = 2.0 * std::abs(max_difference) + 1e-6;
    auto it = std::lower_bound(b_sorted.begin(), b_sorted.end(), centre - window,
                               [&](std::size_t j, double t) { return b[j] < t; });
    for (; it != b_sorted.end() && b[*it] <= centre + window; ++it) {
      const double diff = std::abs(a[i] - (b[*it] + offset));
      if (diff < max_difference) candidates.push_back({diff, i, *it});
    }
  }
  // Python sorts the tuples (diff, a, b); indices break ties between equal stamps.
  std::sort(candidates.begin(), candidates.end(), [&](const Candidate& x, const Candidate& y) {
    return std::tie(x.diff, a[x.i], b[x.j], x.i, x.j) < std::tie(y.diff, a[y.i], b[y.j], y.i, y.j);
  });
  std::vector<bool> a_used(a.size(), false), b_used(b.size(), false);
  std::vector<std::pair<std::size_t, std::size_t>> matches;
  for (const auto& c : candidates) {
    if (a_used[c.i] || b_used[c.j]) continue;
    a_used[c.i] = b_used[c.j] = true;
    matches.emplace_back(c.i, c.j);
  }
  std::sort(matches.begin(), matches.end(), [&](const auto& x, const auto& y) {
    return std::tie(a[x.first], b[x.second], x.first) < std::tie(a[y.first], b[y.second], y.first);
  });
  return matches;
}

TumDataset::TumDataset(const std::string& folder, const DatasetOptions& options)
    : folder_(folder), options_(options) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) {
    const std::string problem = pathProblem(folder);
    fail("dataset folder '{}' {}", folder,
         problem.empty() ? "is a file, not a folder" : problem == "is missing" ? "does not exist" : problem);
  }
  const fs::path dir(folder);
  const std::string rgb_list = (dir / "rgb.txt").string(), depth_list = (dir / "depth.txt").string();
  const std::string associations = (dir / "associations.txt").string();

  // rgb.txt + depth.txt are the benchmark's primary lists and are associated exactly as associate.py does;
  // associations.txt is only a fallback for folders without them (a stale associations.txt -- 7-Scenes'
  // lists three pairs whose colour images are absent -- must not override the lists).
  const bool have_lists = present(rgb_list) && present(depth_list);
  if (!have_lists && present(associations)) {
    frames_ = readAssociations(associations);
  } else {
    const auto rgb = readListFile(rgb_list);
    const auto depth = readListFile(depth_list);
    std::vector<double> rgb_stamps, depth_stamps;
    for (const auto& e : rgb) rgb_stamps.push_back(e.timestamp);
    for (const auto& e : depth) depth_stamps.push_back(e.timestamp);
    for (const auto& [i, j] : associateStamps(rgb_stamps, depth_stamps, 0.0, options.max_difference))
      frames_.push_back({rgb[i].timestamp, rgb[i].path, depth[j].timestamp, depth[j].path});
    if (frames_.empty())
      fail("no matching timestamps between '{}' and '{}' (within {} s)", rgb_list, depth_list,
           options.max_difference);
  }
  for (auto& f : frames_) {  // paths in the lists are relative to the sequence folder
    f.rgb_path = (dir / f.rgb_path).string();
    f.depth_path = (dir / f.depth_path).string();
  }

  const std::string camera_yaml = (dir / "camera.yaml").string();
  if (!options.camera.empty()) {
    sensor_ = resolveCamera(options.camera);
    sensor_source_ = "--camera " + options.camera;
  } else if (present(camera_yaml)) {
    sensor_ = readCameraYaml(camera_yaml);
    sensor_source_ = "camera.yaml";
  } else {
    for (const auto& list : {rgb_list, depth_list, associations}) {
      if (!present(list)) continue;
      if (auto detected = detectTumCamera(list)) {
        sensor_ = *detected;
        sensor_source_ = fmt::format("preset {} (from {} header)", sensor_.name, fs::path(list).filename().string());
        break;
      }
    }
    if (sensor_source_.empty())
      fail("cannot tell the camera of dataset '{}': it has no camera.yaml and its list headers name no TUM "
           "freiburg camera; pass --camera PRESET|FILE (presets: tum_fr1, tum_fr2, tum_fr3, 7scenes, icl_nuim)",
           folder);
  }

  const std::string groundtruth = (dir / "groundtruth.txt").string();
  if (present(groundtruth)) ground_truth_ = readTumTrajectory(groundtruth);
  validateSensor(sensor_, fmt::format("dataset '{}', camera from {}", folder, sensor_source_));
}

RgbdFrame TumDataset::load(std::size_t i) const {
  if (i >= frames_.size()) fail("dataset '{}': frame {} requested, it has {}", folder_, i, frames_.size());
  const FramePair& pair = frames_[i];
  const PinholeCamera& camera = sensor_.camera;
  auto checkSize = [&](const auto& image, const std::string& path) {
    if (image.width() != camera.width || image.height() != camera.height)
      fail("image '{}' is {}x{}, but the camera ({}) is {}x{}", path, image.width(), image.height(), sensor_source_,
           camera.width, camera.height);
  };
  RgbdFrame frame;
  frame.index = static_cast<int>(i);
  frame.timestamp = pair.rgb_timestamp;
  frame.depth = readDepth(pair.depth_path, sensor_.depth);
  checkSize(frame.depth, pair.depth_path);
  frame.colour = readColour(pair.rgb_path);
  checkSize(frame.colour, pair.rgb_path);
  return frame;
}

}  // namespace rgbdslam
