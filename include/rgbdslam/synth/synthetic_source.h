#pragma once
// A synthetic sequence rendered frame by frame as the pipeline asks for it: no PNGs are written or read, so
// a 5000-frame run costs the rendering only (writing such a sequence first took longer than tracking it).
// Depth goes through the 16-bit quantisation of the PNG round trip by default, so the frames are the ones a
// copy written with writeSequence() gives when read back by TumDataset (colour PNGs are lossless).
#include <optional>
#include <string>

#include "rgbdslam/io/frame_source.h"
#include "rgbdslam/synth/generator.h"

namespace rgbdslam::synth {

/// True for "synthetic" and "synthetic:...".
bool isSyntheticSpec(const std::string& spec);
/// "synthetic[:scene[:trajectory]]" on top of `defaults` (empty fields keep the defaults). Error for any
/// other form; the names themselves are checked by Generator.
SynthOptions parseSyntheticSpec(const std::string& spec, SynthOptions defaults = {});

struct SyntheticSourceOptions {
  bool quantise_depth = true;  ///< the PNG round trip's 16-bit depth (quantiseDepth); false = float depth
  /// Reported camera instead of the generator's (`--camera`); its size must be the rendered 640x480 and its
  /// depth encoding quantises the depth. Frames are always rendered with the generator's intrinsics.
  std::optional<SensorConfig> camera;
  std::string camera_source;   ///< sensorSource() for `camera`
};

class SyntheticFrameSource final : public FrameSource {
 public:
  /// Throws Error for invalid synth options or a `camera` whose size differs from the rendered images.
  explicit SyntheticFrameSource(const SynthOptions& options, const SyntheticSourceOptions& source_options = {});

  std::size_t size() const override { return static_cast<std::size_t>(generator_.frames()); }
  /// Renders frame i (Generator::render, then quantiseDepth unless disabled).
  RgbdFrame load(std::size_t i) const override;
  const SensorConfig& sensor() const override { return sensor_; }
  const std::string& sensorSource() const override { return sensor_source_; }
  const std::optional<Trajectory>& groundTruth() const override { return ground_truth_; }
  /// "synthetic:scene:trajectory".
  const std::string& name() const override { return name_; }
  const Generator& generator() const { return generator_; }

 private:
  Generator generator_;
  SyntheticSourceOptions source_options_;
  SensorConfig sensor_;
  std::string sensor_source_, name_;
  std::optional<Trajectory> ground_truth_;
};

}  // namespace rgbdslam::synth
