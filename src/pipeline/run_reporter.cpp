#include "rgbdslam/pipeline/run_reporter.h"

#include <malloc.h>
#include <spdlog/spdlog.h>

#include <cstring>
#include <fstream>

#include "rgbdslam/eval/tum_tools.h"

namespace rgbdslam {
namespace {

/// numpy's median (tum::median), 0 for no samples so reports never hold NaN.
double median(std::vector<double> v) { return v.empty() ? 0.0 : tum::median(std::move(v)); }

double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0.0 : s / v.size();
}

/// A /proc/self/status field in MiB (Linux), 0 when unavailable.
double procStatusMb(const char* field) {
  std::ifstream status("/proc/self/status");
  std::string line;
  const std::size_t n = std::strlen(field);
  while (std::getline(status, line))
    if (line.compare(0, n, field) == 0) return std::stod(line.substr(n)) / 1024.0;
  return 0.0;
}
/// Bytes malloc has handed out and not had back, in MiB (glibc): RSS above it is allocator slack.
double heapInUseMb() {
#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 33))
  const struct mallinfo2 info = mallinfo2();
  return double(info.uordblks + info.hblkhd) / 1048576.0;
#else
  return 0.0;
#endif
}

constexpr std::size_t kRssSampleFrames = 250;

}  // namespace

double peakRssMb() { return procStatusMb("VmHWM:"); }
double rssMb() { return procStatusMb("VmRSS:"); }

void RunReporter::skipped(std::size_t index, const std::string& reason) {
  skipped_.push_back({{"index", index}, {"reason", reason}});
}

void RunReporter::dropped(std::size_t index, double timestamp, double late_s) {
  dropped_.push_back({{"index", index}, {"timestamp", timestamp}, {"late_s", late_s}});
}

void RunReporter::frame(const FrameResult& r, double map_ram_mb) {
  frame_ms_.push_back(r.frame_ms);
  double mapping_ms = 0.0;
  int mapping_stages = 0;
  std::map<std::string, double> this_frame;
  for (const auto& [stage, ms] : r.stage_ms) {
    stage_ms_[stage].push_back(ms);
    this_frame[stage] += ms;
    if (stage == "track" || stage == "integrate" || stage == "raycast") mapping_ms += ms, ++mapping_stages;
  }
  if (mapping_stages == 3) track_integrate_raycast_ms_.push_back(mapping_ms);
  this_frame["frame"] = r.frame_ms;
  // Where in the run the loop waited for the reader (a skipped frame's wait goes to the next processed one).
  this_frame["reader_wait"] = std::exchange(frame_wait_ms_, 0.0);
  for (const auto& [stage, ms] : this_frame) {
    std::vector<double>& v = per_frame_[stage];
    v.resize(processed_, 0.0);  // a stage first seen now did not run on the earlier frames
    v.push_back(ms);
  }
  ++processed_;
  inlier_ratio_.push_back(std::round(r.inlier_ratio * 1e4) / 1e4);
  rmse_.push_back(std::round(r.rmse * 1e6) / 1e6);
  status_.push_back(!r.tracked ? "rejected" : r.recovered ? "recovered" : "tracked");
  if (r.recovered) {
    recovered_.push_back({{"index", r.index}, {"timestamp", r.timestamp}, {"reason", r.message}});
    if (r.unconfirmed.any())
      recovered_.back()["unconfirmed"] = {{"translation", r.unconfirmed.translation},
                                          {"rotation_deg", r.unconfirmed.rotation * 180.0 / M_PI}};
    spdlog::warn("frame {} ({:.6f}): {}", r.index, r.timestamp, r.message);
  }
  if (!r.tracked) {
    failures_.push_back({{"index", r.index}, {"timestamp", r.timestamp}, {"reason", r.message}});
    spdlog::warn("frame {} ({:.6f}): tracking failed ({}); continuing from the motion model, nothing fused", r.index,
                 r.timestamp, r.message);
  }
  if (processed_ % kRssSampleFrames == 0) sampleMemory(map_ram_mb);  // where the memory goes over a long run
}

void RunReporter::sampleMemory(double map_ram_mb) {
  nlohmann::json sample = {{"frame", processed_}, {"rss_mb", rssMb()}, {"heap_in_use_mb", heapInUseMb()}};
  if (map_ram_mb >= 0.0) sample["map_ram_mb"] = map_ram_mb;
  rss_samples_.push_back(sample);
}

void RunReporter::endOfFrames(double map_ram_mb) {
  if (processed_ > 0 && (rss_samples_.empty() || rss_samples_.back().at("frame") != processed_)) sampleMemory(map_ram_mb);
}

void RunReporter::write(nlohmann::json& report, std::size_t frames, double loop_s) const {
  report["frames"] = frames;
  report["frames_skipped"] = skipped_;
  report["tracking_failures"] = failures_;
  report["recovered_frames"] = recovered_;
  report["dropped_frames"] = dropped_;
  report["frame_quality"] = {{"inlier_ratio", inlier_ratio_}, {"rmse_m", rmse_}, {"status", status_},
                             {"note", "per processed frame, in order: the accepted registration's inlier ratio and "
                                      "residual, and how the frame was judged"}};
  nlohmann::json stages;
  for (const auto& [stage, v] : stage_ms_) stages[stage] = {{"median_ms", median(v)}, {"mean_ms", mean(v)}};
  const double median_ms = median(frame_ms_);
  nlohmann::json per_frame;
  for (auto [stage, v] : per_frame_) {
    v.resize(processed_, 0.0);
    for (double& x : v) x = std::round(x * 1000.0) / 1000.0;  // microseconds are plenty
    per_frame[stage] = v;
  }
  report["timing"] = {
      {"median_ms_per_frame", median_ms},
      {"mean_ms_per_frame", mean(frame_ms_)},
      {"wall_s", loop_s},
      // Frames through the whole loop (reading included, on its own thread) per second of wall clock.
      {"wall_fps", loop_s > 0.0 ? double(processed_) / loop_s : 0.0},
      {"realtime_fps_bound", median_ms > 0.0 ? 1000.0 / median_ms : 0.0},
      {"reader_wait_s", reader_wait_ms_ / 1000.0},
      {"note", "per-frame time excludes reading images from disk (stage 'io', on a reader thread ahead of tracking, at the lowest scheduling priority for recorded sources outside --realtime) "
               "and includes what the back-end costs the frame's thread (with the tsdf tracker and backend.fuse_with_tracker, "
               "the default: the sub-map's fusion inside stage 'integrate', which updates both volumes in one pass, and "
               "the sub-map hand-over, stage 'submap'; otherwise stage 'submap_fusion': the fusion into its sub-map "
               "with --sync, else the hand-over to its fusion thread, whose own times are backend.timing.fusion); "
               "wall_fps: processed frames per second of the frame loop's wall time; reader_wait_s: of that wall time, how long "
               "the loop waited for the reader's next frame (decoding is the bound when it is large); per_frame: ms of each stage "
               "(0 where it did not run) and of the whole frame, in processing order, and reader_wait: how long the loop waited for that frame (outside the frame's own time)"},
      {"stages", stages},
      {"per_frame", per_frame}};
  // The dense-mapping budget (docs/mapping.md) is the median of each frame's sum, not the sum of the medians.
  if (!track_integrate_raycast_ms_.empty())
    report["timing"]["median_ms_track_integrate_raycast"] = median(track_integrate_raycast_ms_);
}

}  // namespace rgbdslam
