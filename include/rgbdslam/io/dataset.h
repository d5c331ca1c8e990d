#pragma once
// TUM RGB-D sequences (and 7-Scenes / synthetic ones laid out the same way).
#include <optional>
#include <string>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/image.h"
#include "rgbdslam/io/trajectory.h"

namespace rgbdslam {

/// One "timestamp path" entry of rgb.txt / depth.txt.
struct ListEntry {
  double timestamp = 0.0;
  std::string path;  ///< relative to the sequence folder, as written in the list
};

/// Reads a TUM list file like read_file_list of associate.py. Errors (naming file and line): missing
/// file, a line without timestamp and path, a non-numeric timestamp, timestamps out of order, no entry.
std::vector<ListEntry> readListFile(const std::string& path);

/// associate.py: all pairs with |a - (b + offset)| < max_difference, taken greedily by increasing
/// difference, each stamp used at most once, returned sorted by the first stamp. Indices into a and b.
std::vector<std::pair<std::size_t, std::size_t>> associateStamps(const std::vector<double>& a,
                                                                   const std::vector<double>& b,
                                                                   double offset = 0.0, double max_difference = 0.02);

struct FramePair {
  double rgb_timestamp = 0.0;
  std::string rgb_path;  ///< absolute or relative to the working directory (folder prepended)
  double depth_timestamp = 0.0;
  std::string depth_path;
};

struct RgbdFrame {
  int index = 0;           ///< position in the sequence
  double timestamp = 0.0;  ///< colour timestamp: the trajectory is reported at these stamps
  DepthImage depth;        ///< metres, 0 = invalid
  ColourImage colour;      ///< empty if the dataset has no colour
};

struct DatasetOptions {
  std::string camera;           ///< preset name or camera.yaml path; empty = camera.yaml in folder, else detect
  double max_difference = 0.02;  ///< association window (s)
  bool skip_bad_frames = false;  ///< the pipeline logs and skips frames whose load() throws, instead of failing
};

/// A TUM-layout folder: rgb.txt + depth.txt (associated like associate.py) or associations.txt,
/// optional groundtruth.txt and camera.yaml.
class TumDataset {
 public:
  /// Associates rgb.txt with depth.txt (associate.py, offset 0, options.max_difference); a folder without
  /// both lists uses its associations.txt instead. Camera: options.camera, else camera.yaml in the folder, else the freiburg
  /// camera named in a list header, else Error asking for --camera. Reads groundtruth.txt when present.
  /// Throws Error naming the folder/file for a missing folder or list, empty or unsorted lists, malformed
  /// lines, no matches.
  TumDataset(const std::string& folder, const DatasetOptions& options = {});

  std::size_t size() const { return frames_.size(); }
  const FramePair& entry(std::size_t i) const { return frames_.at(i); }
  /// Loads frame i. Throws Error naming the file for a missing, corrupt, truncated or wrong-format image
  /// (depth not 16-bit single-channel PNG) and for an image whose size differs from the camera's.
  /// The reader never skips: with options().skip_bad_frames the pipeline catches the Error, logs it
  /// with spdlog::warn and goes on with the next frame; without it the Error ends the run.
  RgbdFrame load(std::size_t i) const;
  const SensorConfig& sensor() const { return sensor_; }
  /// Where the camera came from: "camera.yaml", "preset tum_fr1 (from rgb.txt header)", "--camera ...".
  const std::string& sensorSource() const { return sensor_source_; }
  const std::optional<Trajectory>& groundTruth() const { return ground_truth_; }
  const std::string& folder() const { return folder_; }
  const DatasetOptions& options() const { return options_; }

 private:
  std::string folder_;
  DatasetOptions options_;
  SensorConfig sensor_;
  std::string sensor_source_;
  std::vector<FramePair> frames_;
  std::optional<Trajectory> ground_truth_;
};

/// Reads a camera.yaml (keys: width height fx fy cx cy, optional distortion [k1,k2,p1,p2,k3],
/// depth_scale, depth_invalid [..], colour_registered). Missing keys keep `defaults`. Errors name file/key.
SensorConfig readCameraYaml(const std::string& path, const SensorConfig& defaults = {});
void writeCameraYaml(const std::string& path, const SensorConfig& sensor);
/// "--camera" argument: a preset name or a path to a camera.yaml.
SensorConfig resolveCamera(const std::string& preset_or_file);
/// Detects the freiburg camera from a TUM list's header comment ("rgbd_dataset_freiburg1_...");
/// empty when none is named.
std::optional<SensorConfig> detectTumCamera(const std::string& list_path);

}  // namespace rgbdslam
