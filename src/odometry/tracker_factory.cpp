// The tracker registry: every tracker name with its one-line description and its factory, in one table, from
// which makeTracker, trackerNames, `rgbdslam run --list-trackers` and the docs' list all come (no hidden aliases).
#include "rgbdslam/core/error.h"
#include "rgbdslam/odometry/feature_tracker.h"
#include "rgbdslam/odometry/frame_to_frame_icp.h"
#include "rgbdslam/odometry/frame_to_frame_registration.h"
#include "rgbdslam/odometry/frame_to_model.h"
#include "rgbdslam/odometry/grid_tracker.h"
#include "rgbdslam/odometry/tracker.h"

namespace rgbdslam {

const char* toString(CommitKind kind) {
  switch (kind) {
    case CommitKind::Tracked: return "tracked";
    case CommitKind::Recovered: return "recovered";
    case CommitKind::Rejected: return "rejected";
  }
  return "?";
}

TrackingResult trackAndCommit(Tracker& tracker, const RgbdFrame& frame) {
  TrackingResult r = tracker.track(frame);
  const CommitKind kind = !r.tracked ? CommitKind::Rejected : r.recovered ? CommitKind::Recovered : CommitKind::Tracked;
  for (auto& stage : tracker.commit(std::make_shared<const RgbdFrame>(frame), r.T_world_cam, kind))
    r.stage_ms.push_back(std::move(stage));
  return r;
}

namespace {

std::unique_ptr<Tracker> makeRegistrationTracker(const TrackerConfig& config, const PinholeCamera& camera) {
  TrackerConfig c = config;
  if (!configureRegistrationTracker(config.name, c.registration))
    fail("tracker registry: '{}' is not a registration tracker", config.name);
  // Colour from another camera pairs no landmark with its own point (Slam sets it from the sensor): 3-D search,
  // after the name's default alpha (icp-photogeo-*: 0.8).
  if (!config.colour_registered) c.registration.alpha = 0.0f;
  return std::make_unique<FrameToFrameRegistrationTracker>(c, camera);
}

std::vector<TrackerEntry> buildRegistry() {
  std::vector<TrackerEntry> r;
  r.push_back({"tsdf",
               "KinectFusion frame-to-model projective point-to-plane ICP (+ photometric term) against a voxel-hashed "
               "TSDF; the default",
               [](const TrackerConfig& c, const PinholeCamera& cam) -> std::unique_ptr<Tracker> {
                 return std::make_unique<FrameToModelTracker>(c, cam);
               }});
  r.push_back({"icp-p2l-projective", "frame-to-frame coarse-to-fine projective point-to-plane ICP on the organised depth",
               [](const TrackerConfig& c, const PinholeCamera& cam) -> std::unique_ptr<Tracker> {
                 return std::make_unique<FrameToFrameIcpTracker>(c, cam);
               }});
  struct Family {
    const char* prefix;
    const char* what;
  };
  const Family families[] = {{"icp-p2p-", "landmark point-to-point ICP (Horn)"},
                             {"icp-p2l-", "landmark point-to-plane ICP (Gauss-Newton)"},
                             {"icp-p2l-lm-", "landmark point-to-plane ICP (Levenberg-Marquardt)"},
                             {"icp-photogeo-", "seed 000: landmark ICP with 6-D photogeometric nearest neighbours"}};
  const std::pair<const char*, const char*> searches[] = {{"bf", "brute-force search"},
                                                          {"kdtree", "k-d tree search"},
                                                          {"rbc-exact", "exact random ball cover"},
                                                          {"rbc-approx", "approximate random ball cover"}};
  for (const Family& f : families)
    for (const auto& [nn, search] : searches)
      r.push_back({std::string(f.prefix) + nn, std::string(f.what) + ", " + search, makeRegistrationTracker});
  r.push_back({"gicp", "generalized ICP (plane-to-plane) between landmark sets", makeRegistrationTracker});
  r.push_back({"nicp", "normal ICP (seed 002's registration) between landmark sets", makeRegistrationTracker});
  r.push_back({"grid", "seed 001: hypothesis-grid odometry over depth contours and a Chebyshev distance map",
               [](const TrackerConfig& c, const PinholeCamera& cam) -> std::unique_ptr<Tracker> {
                 return std::make_unique<GridTracker>(c, cam, false);
               }});
  r.push_back({"grid+icp", "seed 001's hypothesis grid seeding projective point-to-plane ICP",
               [](const TrackerConfig& c, const PinholeCamera& cam) -> std::unique_ptr<Tracker> {
                 return std::make_unique<GridTracker>(c, cam, true);
               }});
  const std::pair<const char*, const char*> features[] = {
      {"features", "ORB features + MSAC between consecutive frames"},
      {"features+icp", "ORB features + MSAC seeding projective point-to-plane ICP"},
      {"features+icp-sift", "SIFT features + MSAC seeding projective point-to-plane ICP"}};
  for (const auto& [name, what] : features)
    r.push_back({name, what, [](const TrackerConfig& c, const PinholeCamera& cam) { return makeFeatureTracker(c, cam); }});
  return r;
}

}  // namespace

const std::vector<TrackerEntry>& trackerRegistry() {
  static const std::vector<TrackerEntry> registry = buildRegistry();
  return registry;
}

std::vector<std::string> trackerNames() {
  std::vector<std::string> names;
  for (const TrackerEntry& e : trackerRegistry()) names.push_back(e.name);
  return names;
}

std::unique_ptr<Tracker> makeTracker(const TrackerConfig& config, const PinholeCamera& camera) {
  for (const TrackerEntry& e : trackerRegistry())
    if (e.name == config.name) {
      std::unique_ptr<Tracker> tracker = e.make(config, camera);
      if (!tracker) fail("tracker registry: the factory of '{}' made nothing", config.name);
      return tracker;
    }
  std::string known;
  for (const auto& n : trackerNames()) known += (known.empty() ? "" : ", ") + n;
  fail("unknown tracker '{}' (known: {})", config.name, known);
}

}  // namespace rgbdslam
