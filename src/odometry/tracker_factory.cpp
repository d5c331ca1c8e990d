#include "rgbdslam/core/error.h"
#include "rgbdslam/odometry/frame_to_frame_icp.h"
#include "rgbdslam/odometry/tracker.h"

namespace rgbdslam {

std::vector<std::string> trackerNames() { return {"icp-p2l-projective"}; }

std::unique_ptr<Tracker> makeTracker(const TrackerConfig& config, const PinholeCamera& camera) {
  if (config.name == "icp-p2l-projective" || config.name == "kinfu") {
    TrackerConfig c = config;
    c.name = "icp-p2l-projective";
    return std::make_unique<FrameToFrameIcpTracker>(c, camera);
  }
  std::string known;
  for (const auto& n : trackerNames()) known += (known.empty() ? "" : ", ") + n;
  fail("unknown tracker '{}' (known: {})", config.name, known);
}

}  // namespace rgbdslam
