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

/// A sequence of RGB-D frames. Every source streams: next() returns the frames in order and std::nullopt at the
/// end. Sources recorded up front (a folder, a synthetic sequence, a bag) also offer random access -- size() and
/// load(i), for benches and tests that revisit frames; a live sensor (freenect://, openni2://) only streams and
/// does not know how many frames will come (knownSize() is std::nullopt, size() and load() throw).
/// Frames are delivered as recorded (distorted, as the sensor saw them): undistortion happens once, in the
/// Slam facade, for every source.
class FrameSource {
 public:
  virtual ~FrameSource() = default;

  /// The next frame (index = its position in the stream, colour timestamp, depth in metres with 0 = none,
  /// colour), or std::nullopt at the end of the sequence. Throws Error for a frame that cannot be produced (a
  /// corrupt file or message, a device that stopped); the call after that goes on with the frame that follows,
  /// so a reader can log and skip. Default: load(0), load(1), ... for random-access sources.
  virtual std::optional<RgbdFrame> next();
  /// Whether size() and load(i) work. Sources that only stream override this to return false.
  virtual bool randomAccess() const { return true; }
  /// How many frames the whole sequence has, when that is known before streaming: size() for random-access
  /// sources, std::nullopt for a live sensor.
  virtual std::optional<std::size_t> knownSize() const;
  /// Random access (randomAccess() only): the number of frames. Throws Error for a streaming-only source.
  virtual std::size_t size() const;
  /// Random access (randomAccess() only): frame i. Throws Error for a frame that cannot be produced (a missing
  /// or corrupt file, an index out of range) and for a streaming-only source.
  virtual RgbdFrame load(std::size_t i) const;

  virtual const SensorConfig& sensor() const = 0;
  /// Where the camera came from ("camera.yaml", "--camera tum_fr1", "synthetic generator", "camera_info").
  virtual const std::string& sensorSource() const = 0;
  virtual const std::optional<Trajectory>& groundTruth() const = 0;
  /// The folder, the synthetic spec, the bag or the device URI: names the sequence in logs, headers and run.json.
  virtual const std::string& name() const = 0;

 protected:
  std::size_t next_index_ = 0;  ///< what the default next() loads next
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
