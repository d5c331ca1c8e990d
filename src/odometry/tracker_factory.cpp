#include "rgbdslam/core/error.h"
#include "rgbdslam/odometry/feature_tracker.h"
#include "rgbdslam/odometry/frame_to_frame_icp.h"
#include "rgbdslam/odometry/frame_to_frame_registration.h"
#include "rgbdslam/odometry/grid_tracker.h"
#include "rgbdslam/odometry/frame_to_model.h"
#include "rgbdslam/odometry/tracker.h"

namespace rgbdslam {

std::vector<std::string> trackerNames() {
  std::vector<std::string> names{"icp-p2l-projective", "tsdf"};
  for (const char* family : {"icp-p2p-", "icp-p2l-", "icp-p2l-lm-", "icp-photogeo-"})
    for (const char* nn : {"bf", "kdtree", "rbc-exact", "rbc-approx"}) names.push_back(std::string(family) + nn);
  names.push_back("gicp");
  names.push_back("nicp");
  for (const char* grid : {"grid", "grid+icp"}) names.push_back(grid);
  for (const auto& n : featureTrackerNames()) names.push_back(n);
  return names;
}

std::unique_ptr<Tracker> makeTracker(const TrackerConfig& config, const PinholeCamera& camera) {
  if (config.name == "icp-p2l-projective" || config.name == "kinfu") {
    TrackerConfig projective = config;
    projective.name = "icp-p2l-projective";
    return std::make_unique<FrameToFrameIcpTracker>(projective, camera);
  }
  if (config.name == "grid" || config.name == "grid+icp") return std::make_unique<GridTracker>(config, camera, config.name == "grid+icp");
  if (auto features = makeFeatureTracker(config, camera)) return features;
  if (config.name == "tsdf") return std::make_unique<FrameToModelTracker>(config, camera);
  TrackerConfig c = config;
  if (configureRegistrationTracker(config.name, c.registration))
    return std::make_unique<FrameToFrameRegistrationTracker>(c, camera);
  std::string known;
  for (const auto& n : trackerNames()) known += (known.empty() ? "" : ", ") + n;
  fail("unknown tracker '{}' (known: {})", config.name, known);
}

}  // namespace rgbdslam
