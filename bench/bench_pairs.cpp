// Per-pair registration errors against ground truth: every consecutive frame pair (i, i+1) of a TUM-layout
// sequence is registered by a fresh tracker (no motion prior: the second frame starts from the identity) and
// the relative pose is compared with the ground truth interpolated at the two colour stamps
// (io/trajectory.h interpolatePose). Prints one row per tracker: median / mean / max rotation (deg) and
// translation (m) error, failures, and the median time per pair. See docs/recovery.md.
//   bench_pairs DATASET_DIR [TRACKER ...]   (default: icp-p2l-projective features features+icp)
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>
#include <vector>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/timer.h"
#include "rgbdslam/io/dataset.h"
#include "rgbdslam/io/trajectory.h"
#include "rgbdslam/odometry/tracker.h"

using namespace rgbdslam;

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / v.size();
}

}  // namespace

int main(int argc, char** argv) try {
  spdlog::set_level(spdlog::level::warn);
  if (argc < 2) {
    std::fprintf(stderr, "usage: bench_pairs DATASET_DIR [TRACKER ...]\n");
    return 2;
  }
  const TumDataset dataset(argv[1]);
  if (!dataset.groundTruth()) fail("{}: no groundtruth.txt", argv[1]);
  std::vector<std::string> trackers;
  for (int i = 2; i < argc; ++i) trackers.push_back(argv[i]);
  if (trackers.empty()) trackers = {"icp-p2l-projective", "features", "features+icp"};
  const PinholeCamera& camera = dataset.sensor().camera;
  const bool undistort = !camera.distortion.isZero();
  const UndistortMap map = undistort ? makeUndistortMap(camera) : UndistortMap{};
  std::vector<RgbdFrame> frames;
  std::vector<Eigen::Isometry3d> gt;
  for (std::size_t i = 0; i < dataset.size(); ++i) {
    RgbdFrame f = dataset.load(i);
    Eigen::Isometry3d T;
    if (!interpolatePose(*dataset.groundTruth(), f.timestamp, T)) continue;  // no ground truth at this stamp
    if (undistort) {
      f.depth = undistortDepth(f.depth, map);
      if (!f.colour.empty() && dataset.sensor().colour_registered) f.colour = undistortColour(f.colour, map);
    }
    frames.push_back(std::move(f));
    gt.push_back(T);
  }
  std::printf("%s: %zu frames with ground truth, %zu pairs\n", argv[1], frames.size(), frames.size() - 1);
  std::printf("| tracker | rot median (deg) | rot mean | rot max | trans median (m) | trans mean | trans max | failed | ms/pair |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& name : trackers) {
    TrackerConfig config;
    config.name = name;
    std::vector<double> rot, trans, ms;
    int failed = 0;
    for (std::size_t i = 0; i + 1 < frames.size(); ++i) {
      auto tracker = makeTracker(config, camera);
      trackAndCommit(*tracker, frames[i]);
      Timer timer;
      const TrackingResult r = tracker->track(frames[i + 1]);
      ms.push_back(timer.elapsedMs());
      if (!r.tracked) ++failed;
      const Eigen::Isometry3d T_rel_est = r.T_world_cam;  // the first frame is the world
      const Eigen::Isometry3d T_rel_gt = gt[i].inverse() * gt[i + 1];
      const Eigen::Isometry3d E = T_rel_gt.inverse() * T_rel_est;
      rot.push_back(so3::angle(E.linear()) * 180.0 / M_PI);
      trans.push_back(E.translation().norm());
    }
    std::printf("| %s | %.3f | %.3f | %.3f | %.4f | %.4f | %.4f | %d/%zu | %.1f |\n", name.c_str(), median(rot),
                mean(rot), *std::max_element(rot.begin(), rot.end()), median(trans), mean(trans),
                *std::max_element(trans.begin(), trans.end()), failed, rot.size(), median(ms));
  }
  return 0;
} catch (const Error& e) {
  std::fprintf(stderr, "bench_pairs: %s\n", e.what());
  return 1;
}
