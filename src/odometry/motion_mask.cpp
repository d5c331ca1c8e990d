#include "rgbdslam/odometry/motion_mask.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"
#include "rgbdslam/io/file_io.h"

namespace rgbdslam {
namespace {

cv::Mat asMat(const Mask& m) { return cv::Mat(m.height(), m.width(), CV_8U, const_cast<std::uint8_t*>(m.data())); }

/// Keeps the 8-connected components of `mask` with at least `min_area` pixels; their regions (centroids
/// from the valid depth) go to `regions`.
Mask keepLargeComponents(const Mask& mask, int min_area, const DepthImage& depth, const PinholeCamera& camera,
                         std::vector<MaskRegion>* regions) {
  Mask out(mask.width(), mask.height(), 0);
  if (mask.empty()) return out;
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(asMat(mask), labels, stats, centroids, 8, CV_32S);
  std::vector<MaskRegion> found(static_cast<std::size_t>(n));
  std::vector<int> points(static_cast<std::size_t>(n), 0);
  std::vector<char> keep(static_cast<std::size_t>(n), 0);
  for (int i = 1; i < n; ++i) {
    keep[i] = stats.at<int>(i, cv::CC_STAT_AREA) >= min_area;
    MaskRegion& r = found[i];
    r.area = stats.at<int>(i, cv::CC_STAT_AREA);
    r.u0 = stats.at<int>(i, cv::CC_STAT_LEFT), r.v0 = stats.at<int>(i, cv::CC_STAT_TOP);
    r.u1 = r.u0 + stats.at<int>(i, cv::CC_STAT_WIDTH) - 1, r.v1 = r.v0 + stats.at<int>(i, cv::CC_STAT_HEIGHT) - 1;
  }
  for (int v = 0; v < mask.height(); ++v) {
    const int* lrow = labels.ptr<int>(v);
    for (int u = 0; u < mask.width(); ++u) {
      const int l = lrow[u];
      if (l <= 0 || !keep[l]) continue;
      out(u, v) = 1;
      const float z = depth(u, v);
      if (z > 0) {
        found[l].centroid_cam += camera.backproject(u, v, z);
        ++points[l];
      }
    }
  }
  if (regions) {
    regions->clear();
    for (int i = 1; i < n; ++i)
      if (keep[i] && points[i] > 0) {
        found[i].centroid_cam /= points[i];
        regions->push_back(found[i]);
      }
  }
  return out;
}

}  // namespace

double depthNoiseSigma(double z) { return 0.0012 + 0.0019 * (z - 0.4) * (z - 0.4); }

Mask freeSpaceViolations(const DepthImage& current, const DepthImage& reference, const Eigen::Isometry3d& T_ref_cur,
                         const PinholeCamera& camera, const MotionMaskOptions& options, int window) {
  if (current.width() != camera.width || current.height() != camera.height || reference.width() != camera.width ||
      reference.height() != camera.height)
    fail("motion mask: depth images {}x{} / {}x{} do not match the camera {}x{}", current.width(), current.height(),
         reference.width(), reference.height(), camera.width, camera.height);
  const int w = camera.width, h = camera.height;
  Mask out(w, h, 0);
  const Eigen::Matrix3f R = T_ref_cur.linear().cast<float>();
  const Eigen::Vector3f t = T_ref_cur.translation().cast<float>();
  const float fx = float(camera.fx), fy = float(camera.fy), cx = float(camera.cx), cy = float(camera.cy);
  // Closest valid reference depth within the window: erosion (a min filter) with invalid pixels at +inf.
  cv::Mat ref_inf(h, w, CV_32F);
  for (int v = 0; v < h; ++v) {
    const float* r = reference.row(v);
    float* o = ref_inf.ptr<float>(v);
    for (int u = 0; u < w; ++u) o[u] = r[u] > 0 ? r[u] : std::numeric_limits<float>::infinity();
  }
  cv::Mat closest;
  const int k = 2 * std::max(1, window) + 1;
  cv::erode(ref_inf, closest, cv::getStructuringElement(cv::MORPH_RECT, {k, k}), {-1, -1}, 1, cv::BORDER_CONSTANT,
            cv::Scalar(std::numeric_limits<float>::infinity()));
  parallelFor(
      0, h,
      [&](int v) {
        const float* zrow = current.row(v);
        std::uint8_t* orow = out.row(v);
        for (int u = 0; u < w; ++u) {
          const float z = zrow[u];
          if (!(z > 0)) continue;
          const Eigen::Vector3f p((u - cx) / fx * z, (v - cy) / fy * z, z);
          const Eigen::Vector3f q = R * p + t;
          if (q.z() < 0.05f) continue;
          const int ur = static_cast<int>(std::lround(fx * q.x() / q.z() + cx));
          const int vr = static_cast<int>(std::lround(fy * q.y() / q.z() + cy));
          if (ur < 0 || vr < 0 || ur >= w || vr >= h) continue;
          // The closest valid depth around the pixel (min-filtered above): a point next to a reference depth
          // edge is only flagged if it is in front of the foreground side too.
          const float z_ref = closest.at<float>(vr, ur);
          // No verdict where the reference itself has no depth: next to its holes (black or specular surfaces,
          // flickering edges) the window's closest valid depth may belong to the background.
          if (!(reference(ur, vr) > 0)) continue;
          if (!std::isfinite(z_ref)) continue;
          const double sigma = std::hypot(depthNoiseSigma(q.z()), depthNoiseSigma(z_ref));
          const double threshold = std::max(options.min_residual, options.residual_sigmas * sigma);
          if (q.z() < z_ref - threshold) orow[u] = 1;
        }
      },
      16);
  return out;
}

Mask growMovingRegions(const DepthImage& current, const Mask& seeds, const PinholeCamera& camera,
                       const MotionMaskOptions& options, std::vector<MaskRegion>* regions) {
  const int w = current.width(), h = current.height();
  if (seeds.width() != w || seeds.height() != h) fail("motion mask: seed mask size does not match the depth image");
  cv::Mat opened;
  cv::morphologyEx(asMat(seeds), opened, cv::MORPH_OPEN, cv::getStructuringElement(cv::MORPH_RECT, {3, 3}));
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(opened, labels, stats, centroids, 8, CV_32S);

  Mask grown(w, h, 0);
  std::vector<int> queue;
  for (int i = 1; i < n; ++i) {
    if (stats.at<int>(i, cv::CC_STAT_AREA) < options.min_seed_area) continue;
    const int bw = stats.at<int>(i, cv::CC_STAT_WIDTH), bh = stats.at<int>(i, cv::CC_STAT_HEIGHT);
    const int left = stats.at<int>(i, cv::CC_STAT_LEFT), top = stats.at<int>(i, cv::CC_STAT_TOP);
    // A mover's seed is often a sliver along its leading edge: the margin scales with the larger side.
    const int mu = static_cast<int>(std::ceil(options.grow_margin * std::max(bw, bh))), mv = mu;
    const int u0 = std::max(0, left - mu), u1 = std::min(w - 1, left + bw - 1 + mu);
    const int v0 = std::max(0, top - mv), v1 = std::min(h - 1, top + bh - 1 + mv);
    float z_lo = std::numeric_limits<float>::infinity(), z_hi = 0;
    queue.clear();
    for (int v = top; v < top + bh; ++v)
      for (int u = left; u < left + bw; ++u)
        if (labels.at<int>(v, u) == i && current(u, v) > 0) {
          z_lo = std::min(z_lo, current(u, v)), z_hi = std::max(z_hi, current(u, v));
          if (!grown(u, v)) {
            grown(u, v) = 1;
            queue.push_back(v * w + u);
          }
        }
    const std::size_t seed_count = queue.size();
    z_lo -= static_cast<float>(options.grow_band), z_hi += static_cast<float>(options.grow_band);
    // Breadth-first growth over depth-continuous 4-neighbours.
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const int u = queue[head] % w, v = queue[head] / w;
      const float z = current(u, v);
      const float step = static_cast<float>(options.grow_step * std::max(0.5f, z));
      const int nu[4] = {u - 1, u + 1, u, u}, nv[4] = {v, v, v - 1, v + 1};
      for (int k = 0; k < 4; ++k) {
        if (nu[k] < u0 || nu[k] > u1 || nv[k] < v0 || nv[k] > v1) continue;
        std::uint8_t& g = grown(nu[k], nv[k]);
        if (g) continue;
        const float zn = current(nu[k], nv[k]);
        if (!(zn > 0) || zn < z_lo || zn > z_hi || std::abs(zn - z) > step) continue;
        g = 1;
        queue.push_back(nv[k] * w + nu[k]);
      }
    }
    if (static_cast<double>(seed_count) < options.min_seed_fraction * static_cast<double>(queue.size()))
      for (const int p : queue) grown[static_cast<std::size_t>(p)] = 0;  // a sliver claiming a whole surface
  }
  return keepLargeComponents(grown, options.min_area, current, camera, regions);
}

std::vector<MaskRegion> maskRegions(const Mask& mask, const DepthImage& depth, const PinholeCamera& camera) {
  std::vector<MaskRegion> regions;
  keepLargeComponents(mask, 1, depth, camera, &regions);
  return regions;
}

Mask dilateMask(const Mask& mask, int radius_px) {
  if (radius_px <= 0 || mask.empty()) return mask;
  Mask out(mask.width(), mask.height(), 0);
  cv::Mat dst = asMat(out);
  cv::dilate(asMat(mask), dst, cv::getStructuringElement(cv::MORPH_ELLIPSE, {2 * radius_px + 1, 2 * radius_px + 1}));
  return out;
}

std::size_t maskCount(const Mask& mask) {
  std::size_t n = 0;
  for (std::size_t i = 0; i < mask.size(); ++i) n += mask[i] != 0;
  return n;
}

RgbdFrame applyMask(const RgbdFrame& frame, const Mask& mask) {
  RgbdFrame out = frame;
  if (mask.empty()) return out;
  if (mask.width() != frame.depth.width() || mask.height() != frame.depth.height())
    fail("motion mask: mask {}x{} does not match the depth image {}x{}", mask.width(), mask.height(),
         frame.depth.width(), frame.depth.height());
  for (std::size_t i = 0; i < mask.size(); ++i)
    if (mask[i]) out.depth[i] = 0.0f;
  return out;
}

// ---------------------------------------------------------------------------------------------- HOG people

struct PersonDetector::Impl {
  cv::HOGDescriptor hog;
};

PersonDetector::PersonDetector() : impl_(std::make_unique<Impl>()) {
  impl_->hog.setSVMDetector(cv::HOGDescriptor::getDefaultPeopleDetector());
}
PersonDetector::~PersonDetector() = default;

std::vector<PersonDetector::Box> PersonDetector::detect(const ColourImage& colour) const {
  if (colour.empty()) return {};
  cv::Mat rgb(colour.height(), colour.width(), CV_8UC3, const_cast<Rgb8*>(colour.data()));
  cv::Mat grey;
  cv::cvtColor(rgb, grey, cv::COLOR_RGB2GRAY);
  std::vector<cv::Rect> rects;
  std::vector<double> weights;
  impl_->hog.detectMultiScale(grey, rects, weights, 0.0, cv::Size(8, 8), cv::Size(0, 0), 1.05, 2.0);
  std::vector<Box> out;
  for (std::size_t i = 0; i < rects.size(); ++i) {
    const cv::Rect r = rects[i] & cv::Rect(0, 0, colour.width(), colour.height());
    if (r.area() <= 0) continue;
    out.push_back({r.x, r.y, r.x + r.width - 1, r.y + r.height - 1, i < weights.size() ? weights[i] : 0.0});
  }
  return out;
}

Mask personMask(const DepthImage& depth, const std::vector<PersonDetector::Box>& boxes, double band) {
  Mask out(depth.width(), depth.height(), 0);
  for (const auto& b : boxes) {
    // The person's depth: median over the box's central part (the torso), where the detection is surest.
    const int bw = b.u1 - b.u0 + 1, bh = b.v1 - b.v0 + 1;
    std::vector<float> z;
    for (int v = b.v0 + bh / 4; v <= b.v1 - bh / 4; ++v)
      for (int u = b.u0 + bw / 3; u <= b.u1 - bw / 3; ++u)
        if (depth.inside(u, v) && depth(u, v) > 0) z.push_back(depth(u, v));
    if (z.empty()) continue;
    std::nth_element(z.begin(), z.begin() + z.size() / 2, z.end());
    const float z_person = z[z.size() / 2];
    for (int v = std::max(0, b.v0); v <= std::min(depth.height() - 1, b.v1); ++v)
      for (int u = std::max(0, b.u0); u <= std::min(depth.width() - 1, b.u1); ++u)
        if (depth(u, v) > 0 && std::abs(depth(u, v) - z_person) <= band) out(u, v) = 1;
  }
  return out;
}

// ------------------------------------------------------------------------------------------------ masker

MotionMasker::MotionMasker(const PinholeCamera& camera, const MotionMaskOptions& options)
    : camera_(camera.ideal()), options_(options) {
  if (!camera_.valid()) fail("motion mask: invalid camera intrinsics");
  for (const int g : options_.reference_gaps)
    if (g < 1 || g > 120) fail("motion mask: reference gaps must be in 1..120 frames (got {})", g);
  if (!(options_.residual_sigmas > 0) || !(options_.min_residual >= 0) || !(options_.grow_step > 0) ||
      options_.min_area < 1 || options_.min_seed_area < 1 || options_.reference_window < 1 ||
      !(options_.window_per_frame >= 0))
    fail("motion mask: residual_sigmas and grow_step must be positive, min_residual and window_per_frame >= 0, "
         "areas and reference_window >= 1");
  if (options_.hog) people_ = std::make_unique<PersonDetector>();
}

MotionMasker::~MotionMasker() = default;

MotionMasker::Result MotionMasker::compute(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) const {
  Result result;
  Mask seeds(camera_.width, camera_.height, 0);
  for (const int gap : options_.reference_gaps) {
    if (static_cast<std::size_t>(gap) > history_.size()) continue;
    const Past& past = history_[static_cast<std::size_t>(gap) - 1];
    const int window = options_.reference_window + static_cast<int>(std::lround(options_.window_per_frame * (gap - 1)));
    const Mask v =
        freeSpaceViolations(frame.depth, past.depth, past.T_world_cam.inverse() * T_world_cam, camera_, options_, window);
    for (std::size_t i = 0; i < v.size(); ++i) seeds[i] |= v[i];
  }
  result.seed_pixels = maskCount(seeds);
  Mask grown = growMovingRegions(frame.depth, seeds, camera_, options_);
  if (people_) {
    const Mask people = personMask(frame.depth, people_->detect(frame.colour), options_.hog_depth_band);
    result.person_pixels = maskCount(people);
    for (std::size_t i = 0; i < grown.size(); ++i) grown[i] |= people[i];
  }
  const Mask kept = keepLargeComponents(grown, options_.min_area, frame.depth, camera_, &result.regions);
  result.mask = dilateMask(kept, options_.dilate_px);
  return result;
}

void MotionMasker::push(const DepthImage& depth, const Eigen::Isometry3d& T_world_cam) {
  int deepest = 0;
  for (const int g : options_.reference_gaps) deepest = std::max(deepest, g);
  if (deepest == 0) return;
  history_.push_front({depth, T_world_cam});
  while (history_.size() > static_cast<std::size_t>(deepest)) history_.pop_back();
}

// ----------------------------------------------------------------------------------------- Kalman targets

std::vector<TargetSample> TargetTracker::update(double timestamp, const std::vector<Eigen::Vector3d>& centroids_world) {
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  // Predict every target to `timestamp` (constant velocity, white-acceleration process noise).
  for (Target& target : targets_) {
    const double dt = std::max(0.0, timestamp - target.t);
    Mat6 F = Mat6::Identity();
    F.block<3, 3>(0, 3) = dt * Eigen::Matrix3d::Identity();
    const double q = options_.target_accel_sigma * options_.target_accel_sigma;
    Mat6 Q = Mat6::Zero();
    Q.block<3, 3>(0, 0) = q * dt * dt * dt * dt / 4 * Eigen::Matrix3d::Identity();
    Q.block<3, 3>(0, 3) = Q.block<3, 3>(3, 0) = q * dt * dt * dt / 2 * Eigen::Matrix3d::Identity();
    Q.block<3, 3>(3, 3) = q * dt * dt * Eigen::Matrix3d::Identity();
    target.x = F * target.x;
    target.P = F * target.P * F.transpose() + Q;
    target.t = timestamp;
  }
  // Greedy association, closest (target, region) pairs first.
  struct Pair {
    double distance;
    std::size_t target, region;
  };
  std::vector<Pair> pairs;
  for (std::size_t i = 0; i < targets_.size(); ++i)
    for (std::size_t j = 0; j < centroids_world.size(); ++j) {
      const double d = (targets_[i].x.head<3>() - centroids_world[j]).norm();
      if (d <= options_.target_gate) pairs.push_back({d, i, j});
    }
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) {
    return a.distance != b.distance ? a.distance < b.distance : (a.target != b.target ? a.target < b.target : a.region < b.region);
  });
  std::vector<char> target_used(targets_.size(), 0), region_used(centroids_world.size(), 0);
  std::vector<TargetSample> out;
  const double r = options_.target_meas_sigma * options_.target_meas_sigma;
  for (const Pair& p : pairs) {
    if (target_used[p.target] || region_used[p.region]) continue;
    target_used[p.target] = region_used[p.region] = 1;
    Target& target = targets_[p.target];
    // Update with H = [I 0].
    const Eigen::Matrix3d S = target.P.block<3, 3>(0, 0) + r * Eigen::Matrix3d::Identity();
    const Eigen::Matrix<double, 6, 3> K = target.P.block<6, 3>(0, 0) * S.inverse();
    target.x += K * (centroids_world[p.region] - target.x.head<3>());
    target.P = (Mat6::Identity() - K * Eigen::Matrix<double, 3, 6>::Identity()) * target.P;
    target.missed = 0;
    out.push_back({timestamp, target.id, target.x.head<3>(), target.x.tail<3>()});
  }
  for (std::size_t i = 0; i < targets_.size(); ++i)
    if (!target_used[i]) ++targets_[i].missed;
  std::erase_if(targets_, [&](const Target& t) { return t.missed > options_.target_max_missed; });
  for (std::size_t j = 0; j < centroids_world.size(); ++j) {
    if (region_used[j]) continue;
    Target t;
    t.id = next_id_++;
    t.x << centroids_world[j], Eigen::Vector3d::Zero();
    t.P = Mat6::Zero();
    t.P.block<3, 3>(0, 0) = r * Eigen::Matrix3d::Identity();
    t.P.block<3, 3>(3, 3) = Eigen::Matrix3d::Identity();  // walking speed is unknown: ~1 m/s
    t.t = timestamp;
    targets_.push_back(t);
    out.push_back({timestamp, t.id, centroids_world[j], Eigen::Vector3d::Zero()});
  }
  history_.insert(history_.end(), out.begin(), out.end());
  return out;
}

void writeTargets(const std::string& path, const std::vector<TargetSample>& samples, const std::string& header) {
  std::string text = "# " + header + "\n# timestamp tx ty tz qx qy qz qw target_id (Kalman-filtered 3-D centroid of a masked moving region, world frame)\n";
  for (const auto& s : samples) {
    if (!s.position.allFinite()) fail("targets: non-finite position for target {} at {:.6f}", s.id, s.timestamp);
    text += fmt::format("{:.6f} {:.6f} {:.6f} {:.6f} 0 0 0 1 {}\n", s.timestamp, s.position.x(), s.position.y(),
                        s.position.z(), s.id);
  }
  writeFileAtomic(path, text);
}

}  // namespace rgbdslam
