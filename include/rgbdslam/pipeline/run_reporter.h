#pragma once
// The run's bookkeeping, apart from the algorithm: per-frame stage timings, tracking failures, recoveries, skipped and
// dropped frames, memory samples; written into run.json's "frames_*", "tracking_failures", "recovered_frames",
// "dropped_frames", "timing" (medians, means, wall-clock rate, per-frame arrays) blocks.
#include <cstddef>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "rgbdslam/pipeline/slam.h"

namespace rgbdslam {

/// Peak resident set size of this process in MiB (Linux /proc/self/status VmHWM; 0 when unavailable).
double peakRssMb();
/// Current resident set size of this process in MiB.
double rssMb();

class RunReporter {
 public:

  void io(double ms) { stage_ms_["io"].push_back(ms); }
  /// Time the frame loop spent waiting for the reader's next frame.
  void waited(double ms) { reader_wait_ms_ += ms, frame_wait_ms_ += ms; }
  void skipped(std::size_t index, const std::string& reason);
  /// A frame the real-time mode dropped because the tracker was `late_s` behind the sequence clock.
  void dropped(std::size_t index, double timestamp, double late_s);
  /// One processed frame; map_ram_mb < 0 when the tracker has no TSDF.
  void frame(const FrameResult& r, double map_ram_mb);
  /// After the last frame: a memory sample there too (unless one was just taken).
  void endOfFrames(double map_ram_mb);
  std::size_t trackingFailures() const { return failures_.size(); }
  const nlohmann::json& rssSamples() const { return rss_samples_; }
  /// Fills report's frame lists and "timing"; `loop_s` is the wall time of the frame loop.
  void write(nlohmann::json& report, std::size_t frames, double loop_s) const;

 private:
  void sampleMemory(double map_ram_mb);
  std::map<std::string, std::vector<double>> stage_ms_;
  std::vector<double> frame_ms_;
  std::vector<double> track_integrate_raycast_ms_;  ///< per frame, for trackers with a dense map (tsdf)
  std::map<std::string, std::vector<double>> per_frame_;  ///< every stage per processed frame (0 when not run)
  nlohmann::json skipped_ = nlohmann::json::array(), failures_ = nlohmann::json::array();
  nlohmann::json recovered_ = nlohmann::json::array(), dropped_ = nlohmann::json::array();
  nlohmann::json rss_samples_ = nlohmann::json::array();
  std::vector<double> inlier_ratio_, rmse_;   ///< per processed frame: the accepted registration's quality
  std::vector<std::string> status_;           ///< per processed frame: tracked | recovered | rejected
  std::size_t processed_ = 0;
  double reader_wait_ms_ = 0;
  double frame_wait_ms_ = 0;  ///< waited since the last processed frame (per_frame "reader_wait")
};

}  // namespace rgbdslam
