#pragma once
// Where `rgbdslam run` gets its frames: a TUM-layout folder on disk, or a sequence rendered on the fly
// (synth/synthetic_source.h). The pipeline only sees this interface.
#include <memory>
#include <optional>
#include <string>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/trajectory.h"

namespace rgbdslam {

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual std::size_t size() const = 0;
  /// Frame i (index, colour timestamp, depth in metres, colour). Throws Error for a frame that cannot be
  /// produced (a missing or corrupt file, an index out of range).
  virtual RgbdFrame load(std::size_t i) const = 0;
  virtual const SensorConfig& sensor() const = 0;
  /// Where the camera came from ("camera.yaml", "--camera tum_fr1", "synthetic generator").
  virtual const std::string& sensorSource() const = 0;
  virtual const std::optional<Trajectory>& groundTruth() const = 0;
  /// The folder, or the synthetic spec: names the sequence in logs, headers and run.json.
  virtual const std::string& name() const = 0;
};

/// A TumDataset behind the FrameSource interface.
class TumFrameSource final : public FrameSource {
 public:
  TumFrameSource(const std::string& folder, const DatasetOptions& options = {}) : dataset_(folder, options) {}
  std::size_t size() const override { return dataset_.size(); }
  RgbdFrame load(std::size_t i) const override { return dataset_.load(i); }
  const SensorConfig& sensor() const override { return dataset_.sensor(); }
  const std::string& sensorSource() const override { return dataset_.sensorSource(); }
  const std::optional<Trajectory>& groundTruth() const override { return dataset_.groundTruth(); }
  const std::string& name() const override { return dataset_.folder(); }
  const TumDataset& dataset() const { return dataset_; }

 private:
  TumDataset dataset_;
};

/// Depth as it comes back from a 16-bit PNG written by writeDepth and read by readDepth with `encoding`
/// (round(d * scale) kept when in [1, 65535], then raw / scale, invalid raw values 0), without the files:
/// a sequence rendered in memory then gives the same frames as its copy on disk.
DepthImage quantiseDepth(const DepthImage& depth, const DepthEncoding& encoding);

}  // namespace rgbdslam
