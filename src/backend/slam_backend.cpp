#include "rgbdslam/backend/slam_backend.h"

#include "rgbdslam/backend/diagnostics.h"
#include "rgbdslam/backend/tsdf_submap_model.h"

#include <spdlog/spdlog.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <cmath>
#include <limits>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"
#include "rgbdslam/core/thread_priority.h"

namespace rgbdslam {
namespace {

constexpr double kDeg = M_PI / 180.0;
constexpr std::size_t kNoRecord = std::numeric_limits<std::size_t>::max();

/// Covariance of a left-perturbation twist of T_target_source expressed for the right perturbation of
/// T_a_target * T_target_source: d_left(a) = Ad(T_a_target) d_left(target), d_right = Ad(T_edge)^-1 d_left(a).
Matrix6d rightCovariance(const Eigen::Isometry3d& T_a_target, const Eigen::Isometry3d& T_edge,
                         const Matrix6d& information_left) {
  const Matrix6d cov_left = information_left.ldlt().solve(Matrix6d::Identity());
  const Matrix6d A = se3::adjoint(T_edge.inverse()) * se3::adjoint(T_a_target);
  const Matrix6d cov = A * cov_left * A.transpose();
  return 0.5 * (cov + cov.transpose());
}

Matrix6d symmetricInverse(const Matrix6d& m) {
  const Matrix6d inv = m.ldlt().solve(Matrix6d::Identity());
  return 0.5 * (inv + inv.transpose());
}

bool finitePose(const Eigen::Isometry3d& T) { return se3::isValid(T, 1e-5); }

}  // namespace

RegistrationCloud overlapCloud(const RegistrationCloud& cloud, const Eigen::Isometry3d& T_other_cloud,
                               const PinholeCamera& camera, double margin) {
  RegistrationCloud out;
  const Landmarks& l = cloud.landmarks;
  const double u_max = camera.width - 1 - margin, v_max = camera.height - 1 - margin;
  for (std::size_t k = 0; k < l.size(); ++k) {
    const Eigen::Vector3d p = T_other_cloud * Eigen::Vector3d(l.x[k], l.y[k], l.z[k]);
    if (!(p.z() > 0)) continue;
    const Eigen::Vector2d uv = camera.project(p);
    if (!(uv.x() >= margin && uv.x() <= u_max && uv.y() >= margin && uv.y() <= v_max)) continue;
    Landmarks& o = out.landmarks;
    o.x.push_back(l.x[k]), o.y.push_back(l.y[k]), o.z.push_back(l.z[k]);
    o.r.push_back(l.r[k]), o.g.push_back(l.g[k]), o.b.push_back(l.b[k]);
    o.u.push_back(l.u[k]), o.v.push_back(l.v[k]);
    if (cloud.hasNormals()) out.normals.push_back(cloud.normals[k]);
    if (!cloud.curvature.empty()) out.curvature.push_back(cloud.curvature[k]);
  }
  return out;
}

RegistrationResult registerOverlap(const RegistrationCloud& source, const RegistrationCloud& target,
                                   const Eigen::Isometry3d& T_target_source, const PinholeCamera& camera,
                                   const RegistrationOptions& options, double margin) {
  const RegistrationCloud s = overlapCloud(source, T_target_source, camera, margin);
  const RegistrationCloud t = overlapCloud(target, T_target_source.inverse(), camera, margin);
  return registerClouds(s, t, T_target_source, options);
}

CompactView makeCompactView(const RgbdFrame& frame, const PinholeCamera& camera, int factor) {
  factor = std::max(1, factor);
  CompactView v;
  const int w = frame.depth.width() / factor, h = frame.depth.height() / factor;
  // Pixel x of the view is pixel factor * x + factor / 2 of the frame (the depth sampled there).
  v.camera = camera;
  v.camera.width = w, v.camera.height = h;
  v.camera.fx = camera.fx / factor, v.camera.fy = camera.fy / factor;
  v.camera.cx = (camera.cx - factor / 2) / factor, v.camera.cy = (camera.cy - factor / 2) / factor;
  v.depth = DepthImage(w, h, 0.0f);
  const bool colour = !frame.colour.empty() && frame.colour.width() == frame.depth.width() &&
                      frame.colour.height() == frame.depth.height();
  if (colour) v.grey = GreyImage(w, h, 0.0f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int u0 = x * factor, v0 = y * factor;
      const float z = frame.depth(u0 + factor / 2, v0 + factor / 2);
      v.depth(x, y) = std::isfinite(z) && z > 0 ? z : 0.0f;
      if (!colour) continue;
      float sum = 0;
      for (int dv = 0; dv < factor; ++dv)
        for (int du = 0; du < factor; ++du) {
          const Rgb8 c = frame.colour(u0 + du, v0 + dv);
          sum += 0.299f * c.r + 0.587f * c.g + 0.114f * c.b;
        }
      v.grey(x, y) = sum / float(factor * factor);
    }
  return v;
}

namespace {

struct OneWayConsistency {
  std::size_t valid = 0, overlap = 0, consistent = 0, free_space = 0;
  std::vector<std::pair<float, float>> grey;  ///< consistent pairs' (source, target) grey
};

/// Pixels of `source` mapped by T_target_source into `target` (the depth test of a z-buffer).
OneWayConsistency oneWay(const CompactView& source, const CompactView& target, const Eigen::Isometry3d& T,
                         double tolerance, double tolerance_quadratic) {
  OneWayConsistency c;
  const bool grey = !source.grey.empty() && !target.grey.empty();
  for (int y = 0; y < source.depth.height(); ++y)
    for (int x = 0; x < source.depth.width(); ++x) {
      const float z = source.depth(x, y);
      if (!(z > 0)) continue;
      ++c.valid;
      const Eigen::Vector3d p = T * source.camera.backproject(x, y, z);
      if (!(p.z() > 0.05)) continue;
      const Eigen::Vector2d uv = target.camera.project(p);
      const int u = int(std::lround(uv.x())), v = int(std::lround(uv.y()));
      if (!target.depth.inside(u, v)) continue;
      const float zt = target.depth(u, v);
      if (!(zt > 0)) continue;
      ++c.overlap;
      const double tau = tolerance + tolerance_quadratic * zt * zt;
      if (std::abs(p.z() - zt) <= tau) {
        ++c.consistent;
        if (grey) c.grey.push_back({source.grey(x, y), target.grey(u, v)});
      } else if (p.z() < zt - tau) {
        ++c.free_space;  // the target saw through the place where the source has a surface
      }
    }
  return c;
}

double ncc(const std::vector<std::pair<float, float>>& pairs) {
  if (pairs.size() < 20) return -1;
  double ma = 0, mb = 0;
  for (const auto& [a, b] : pairs) ma += a, mb += b;
  ma /= pairs.size(), mb /= pairs.size();
  double sab = 0, saa = 0, sbb = 0;
  for (const auto& [a, b] : pairs) sab += (a - ma) * (b - mb), saa += (a - ma) * (a - ma), sbb += (b - mb) * (b - mb);
  return saa > 0 && sbb > 0 ? sab / std::sqrt(saa * sbb) : -1;
}

}  // namespace

ViewConsistency viewConsistency(const CompactView& source, const CompactView& target,
                                const Eigen::Isometry3d& T_target_source, double tolerance,
                                double tolerance_quadratic) {
  const OneWayConsistency a = oneWay(source, target, T_target_source, tolerance, tolerance_quadratic);
  const OneWayConsistency b = oneWay(target, source, T_target_source.inverse(), tolerance, tolerance_quadratic);
  ViewConsistency out;
  auto frac = [](std::size_t n, std::size_t d) { return d ? double(n) / double(d) : 0.0; };
  out.overlap = std::min(frac(a.overlap, a.valid), frac(b.overlap, b.valid));
  out.consistent = std::min(frac(a.consistent, a.overlap), frac(b.consistent, b.overlap));
  out.free_space = std::max(frac(a.free_space, a.overlap), frac(b.free_space, b.overlap));
  out.pairs = a.consistent + b.consistent;
  if (!source.grey.empty() && !target.grey.empty()) {
    std::vector<std::pair<float, float>> all = a.grey;
    for (const auto& [t, s2] : b.grey) all.push_back({s2, t});
    out.ncc = ncc(all);
  }
  return out;
}

RegistrationOptions BackendOptions::defaultRegistration() {
  RegistrationOptions r;
  r.metric = RegistrationMetric::Nicp;  // Sect. III: NICP, which also gives the covariance of the result
  r.solver = RegistrationSolver::GaussNewton;
  r.search = "kdtree";
  r.max_distance = 0.1f;
  r.max_iterations = 30;
  r.kernel = RobustKernel::Huber;
  r.kernel_scale = 0.02;
  return r;
}

LandmarkOptions BackendOptions::defaultLandmarks() {
  LandmarkOptions l;
  l.count = 4096;
  l.border_fraction = 0.05;
  return l;
}

PyramidOptions BackendOptions::defaultPyramid() {
  PyramidOptions p;
  p.levels = 1;
  return p;
}

std::string toString(SequentialRegistration mode) {
  switch (mode) {
    case SequentialRegistration::Always: return "always";
    case SequentialRegistration::AfterLoss: return "after-loss";
    case SequentialRegistration::Never: return "never";
  }
  return "?";
}

SequentialRegistration parseSequentialRegistration(const std::string& name) {
  if (name == "always") return SequentialRegistration::Always;
  if (name == "after-loss") return SequentialRegistration::AfterLoss;
  if (name == "never") return SequentialRegistration::Never;
  fail("backend.sequential_registration must be always, after-loss or never (got '{}')", name);
}

void validate(const BackendOptions& o) {
  if (!(o.submap_translation > 0)) fail("backend.submap_translation must be > 0 (got {})", o.submap_translation);
  if (!(o.submap_rotation_deg > 0)) fail("backend.submap_rotation_deg must be > 0 (got {})", o.submap_rotation_deg);
  if (o.queue_capacity < 1) fail("backend.queue_capacity must be >= 1 (got {})", o.queue_capacity);
  if (o.thread_nice < 0 || o.thread_nice > 19) fail("backend.thread_nice must be in [0, 19] (got {})", o.thread_nice);
  if (o.submap_seed_frames < 0 || o.submap_seed_frames > 100)
    fail("backend.submap_seed_frames must be in [0, 100] (got {})", o.submap_seed_frames);
  if (!(o.registration_sigma_floor_translation > 0) || !(o.registration_sigma_floor_rotation_deg > 0))
    fail("backend.registration_sigma_floor_translation and _rotation_deg must be > 0");
  if (!(o.frame_sigma_translation > 0) || !(o.frame_sigma_rotation_deg > 0))
    fail("backend.frame_sigma_translation and frame_sigma_rotation_deg must be > 0");
  if (!(o.min_inlier_ratio >= 0 && o.min_inlier_ratio <= 1))
    fail("backend.min_inlier_ratio must be in [0, 1] (got {})", o.min_inlier_ratio);
  for (const auto& [name, v] : {std::pair{"odometry_sigma_translation", o.odometry_sigma_translation},
                                {"odometry_sigma_rotation_deg", o.odometry_sigma_rotation_deg},
                                {"loop_distance", o.loop_distance},
                                {"loop_angle_deg", o.loop_angle_deg},
                                {"loop_max_sigma_translation", o.loop_max_sigma_translation},
                                {"loop_max_sigma_rotation_deg", o.loop_max_sigma_rotation_deg},
                                {"loop_max_rmse", o.loop_max_rmse},
                                {"loop_max_correction", o.loop_max_correction},
                                {"unconfirmed_sigma_scale", o.unconfirmed_sigma_scale}})
    if (!(v >= 0) || !std::isfinite(v)) fail("backend.{} must be finite and >= 0 (got {})", name, v);
  for (const auto& [name, v] : {std::pair{"odometry_sigma_floor_translation", o.odometry_sigma_floor_translation},
                                {"odometry_sigma_floor_rotation_deg", o.odometry_sigma_floor_rotation_deg},
                                {"loop_sigma_floor_translation", o.loop_sigma_floor_translation},
                                {"loop_sigma_floor_rotation_deg", o.loop_sigma_floor_rotation_deg}})
    if (!(v > 0) || !std::isfinite(v)) fail("backend.{} must be > 0 (got {})", name, v);
  if (o.loop_exclude_recent < 1) fail("backend.loop_exclude_recent must be >= 1 (got {})", o.loop_exclude_recent);
  if (o.loop_max_candidates < 0) fail("backend.loop_max_candidates must be >= 0 (got {})", o.loop_max_candidates);
  if (!(o.loop_min_inlier_ratio >= 0 && o.loop_min_inlier_ratio <= 1))
    fail("backend.loop_min_inlier_ratio must be in [0, 1] (got {})", o.loop_min_inlier_ratio);
  if (!(o.loop_alpha >= 0 && o.loop_alpha <= 1)) fail("backend.loop_alpha must be in [0, 1] (got {})", o.loop_alpha);
  if (o.loop_seed_turns < 0) fail("backend.loop_seed_turns must be >= 0 (got {})", o.loop_seed_turns);
  if (!(o.loop_seed_skip_inlier_ratio >= 0.0) || !std::isfinite(o.loop_seed_skip_inlier_ratio))
    fail("backend.loop_seed_skip_inlier_ratio must be >= 0 (got {})", o.loop_seed_skip_inlier_ratio);
  if (!(o.loop_seed_turn_deg > 0) || !std::isfinite(o.loop_seed_turn_deg))
    fail("backend.loop_seed_turn_deg must be > 0 (got {})", o.loop_seed_turn_deg);
  if (!std::isfinite(o.loop_overlap_margin))
    fail("backend.loop_overlap_margin must be finite (got {})", o.loop_overlap_margin);
  if (o.view_factor < 1 || o.view_factor > 16) fail("backend.view_factor must be in [1, 16] (got {})", o.view_factor);
  for (const auto& [name, v] : {std::pair{"loop_consistency_tolerance", o.loop_consistency_tolerance},
                                {"loop_consistency_tolerance_quadratic", o.loop_consistency_tolerance_quadratic},
                                {"loop_min_overlap", o.loop_min_overlap},
                                {"loop_min_consistent", o.loop_min_consistent},
                                {"loop_max_free_space", o.loop_max_free_space}})
    if (!(v >= 0) || !std::isfinite(v)) fail("backend.{} must be finite and >= 0 (got {})", name, v);
  if (!(o.loop_min_innovation_chi2 >= 0)) fail("backend.loop_min_innovation_chi2 must be >= 0 (got {})", o.loop_min_innovation_chi2);
  if (!std::isfinite(o.loop_min_ncc)) fail("backend.loop_min_ncc must be finite (got {})", o.loop_min_ncc);
  if (!(o.loop_covariance_scale > 0) || !std::isfinite(o.loop_covariance_scale))
    fail("backend.loop_covariance_scale must be > 0 (got {})", o.loop_covariance_scale);
  if (!(o.gate.sequential_chi2_max > 0) || o.gate.max_rounds < 0 || !(o.gate.loop_chi2_tolerance >= 0))
    fail("backend.gate_sequential_chi2_max must be > 0 (got {})", o.gate.sequential_chi2_max);
  validate(o.registration);
  validate(o.landmarks);
  validate(o.optimizer);
  validate(o.cloud);
}

nlohmann::json TimingStats::toJson() const {
  if (samples_ms.empty()) return {{"count", 0}};
  double sum = 0, lo = samples_ms.front(), hi = samples_ms.front();
  for (double v : samples_ms) sum += v, lo = std::min(lo, v), hi = std::max(hi, v);
  const double mean = sum / samples_ms.size();
  double var = 0;
  for (double v : samples_ms) var += (v - mean) * (v - mean);
  var /= samples_ms.size();
  std::vector<double> sorted = samples_ms;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  return {{"count", samples_ms.size()}, {"mean_ms", mean},  {"min_ms", lo},
          {"max_ms", hi},               {"variance_ms2", var}, {"median_ms", sorted[sorted.size() / 2]},
          {"total_ms", sum}};
}

RegistrationCloud makeBackendCloud(const RgbdFrame& frame, const PinholeCamera& camera, const BackendOptions& options) {
  PyramidOptions pyramid = options.pyramid;
  pyramid.levels = 1;
  const FramePyramid level0 = buildFramePyramid(frame.depth, camera, pyramid);
  const PyramidLevel& l0 = level0.levels[0];
  const Landmarks landmarks = extractLandmarks(l0.depth, frame.colour, camera, options.landmarks, &l0.normals);
  RegistrationCloud cloud = makeRegistrationCloud(landmarks, l0.normals);
  if (options.registration.metric == RegistrationMetric::Nicp) fillCurvature(cloud, l0.vertices);
  return cloud;
}

SlamBackend::SlamBackend(const BackendOptions& options, const PinholeCamera& camera, SubmapModelFactory model_factory)
    : options_(options),
      camera_(camera.ideal()),
      model_factory_(model_factory ? std::move(model_factory) : pointCloudModelFactory(options.cloud)),
      fusion_queue_(std::size_t(std::max(1, options.queue_capacity))),
      submap_queue_(std::size_t(std::max(1, options.queue_capacity))),
      registered_queue_(std::size_t(std::max(1, options.queue_capacity))) {
  validate(options_);
  if (!camera_.valid()) fail("backend: invalid camera {}x{}", camera_.width, camera_.height);
  if (!options_.sync) {
    // Below the frame loop (issue 13, real time): on 2 cores loop search (~0.6 s of CPU per sub-map on a
    // 789-frame fr1/rpy revisit) took its share of every frame's parallel stages; the handlers only add latency.
    const auto behind = [nice = options_.thread_nice] {
      if (nice > 0 && !niceThisThread(nice)) spdlog::debug("a back-end thread keeps its priority: {}", std::strerror(errno));
    };
    fusion_thread_ = std::thread([this, behind] { behind(); fusionLoop(); });
    registration_thread_ = std::thread([this, behind] { behind(); registrationLoop(); });
    graph_thread_ = std::thread([this, behind] { behind(); graphLoop(); });
  }
}

SlamBackend::~SlamBackend() {
  fusion_queue_.close();
  if (fusion_thread_.joinable()) fusion_thread_.join();
  submap_queue_.close();
  registered_queue_.close();
  if (registration_thread_.joinable()) registration_thread_.join();
  if (graph_thread_.joinable()) graph_thread_.join();
}

void SlamBackend::rethrowIfFailed() {
  std::lock_guard lock(error_mutex_);
  if (error_) std::rethrow_exception(error_);
}

void SlamBackend::startSubmap(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) {
  current_ = std::make_shared<Submap>();
  current_->id = next_submap_id_++;
  current_->T_world_submap_odometry = T_world_cam;
  current_->first = {frame, Eigen::Isometry3d::Identity()};
  current_->model = model_factory_(camera_);
  last_T_submap_cam_ = Eigen::Isometry3d::Identity();
}

void SlamBackend::fusionLoop() {
  try {
    while (auto job = fusion_queue_.pop()) {
      const Timer fusion;
      job->submap->model->integrate(*job->frame, job->T_submap_cam);
      fusion_ms_.add(fusion.elapsedMs());  // read by finish() after the join
      job.reset();                          // the frame is released before the count says it is done
      {
        const std::lock_guard lock(fusion_mutex_);
        ++fusions_done_;
      }
      fusion_progress_.notify_all();
    }
  } catch (...) {
    {
      const std::lock_guard lock(error_mutex_);
      if (!error_) error_ = std::current_exception();
    }
    {
      const std::lock_guard lock(fusion_mutex_);
      fusion_failed_ = true;
    }
    fusion_queue_.close();
    fusion_progress_.notify_all();
  }
}

void SlamBackend::waitForFusions() {
  if (options_.sync) return;
  std::unique_lock lock(fusion_mutex_);
  fusion_progress_.wait(lock, [this] { return fusion_failed_ || fusions_done_ == fusions_queued_; });
  lock.unlock();
  rethrowIfFailed();
}

void SlamBackend::closeCurrentSubmap() {
  // Every frame of the sub-map is in its model before anything reads it.
  waitForFusions();
  // The last frame is the one before the frame starting the next sub-map.
  current_->last = {*last_frame_, last_T_submap_cam_};  // one copy per sub-map, not per frame
  last_frame_.reset();
  current_->closed_at_ms = clock_.elapsedMs();
  if (options_.sync) {
    graphStep(registrationStep(std::move(current_)));
  } else {
    if (!pending_.empty() || submap_queue_.size() >= submap_queue_.capacity()) ++deferred_pushes_;
    pending_.push_back(std::move(current_));
    flushPending(false);
    max_pending_ = std::max(max_pending_, pending_.size());
  }
  current_.reset();
}

void SlamBackend::flushPending(bool wait) {
  while (!pending_.empty()) {
    if (wait) {
      // Closed only by a failed handler: finish() rethrows its error after the join.
      if (!submap_queue_.push(std::move(pending_.front()))) return;
    } else if (!submap_queue_.tryPush(pending_.front())) {
      return;  // full: the rest stays pending, in order, for a later frame
    }
    pending_.pop_front();
  }
}

SlamBackend::OpenSubmap SlamBackend::openSubmapFor(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam) {
  if (finished_) fail("backend: openSubmapFor after finish");
  if (!finitePose(T_world_cam)) fail("backend: frame {} has a non-finite or non-rigid pose", frame.index);
  rethrowIfFailed();
  bool started = false;
  if (current_) {
    const Eigen::Isometry3d T_submap_cam = current_->T_world_submap_odometry.inverse() * T_world_cam;
    // Sect. III-1: the boundary depends only on the motion, never on how far behind the back-end is.
    if (submapLimitReached(T_submap_cam, options_.submap_translation, options_.submap_rotation_deg * kDeg)) {
      if (options_.track_submap && options_.submap_seed_previous) {
        // The hand-over for a tracker that tracks the open sub-map: the new sub-map starts with the previous one's
        // surface resampled into its frame (while the previous one is still open here), then the previous closes.
        std::shared_ptr<Submap> previous = current_;
        const Eigen::Isometry3d last_T = last_T_submap_cam_;
        startSubmap(frame, T_world_cam);
        std::shared_ptr<Submap> next = current_;
        const auto* from = dynamic_cast<const TsdfSubmapModel*>(previous->model.get());
        auto* to = dynamic_cast<TsdfSubmapModel*>(next->model.get());
        if (from && to) {
          const Timer seed;
          fuseVolumeInto(from->volume(),
                         (next->T_world_submap_odometry * to->volumePose()).inverse() *
                             previous->T_world_submap_odometry * from->volumePose(),
                         to->openVolume());
          seed_ms_.add(seed.elapsedMs());
        }
        current_ = std::move(previous);
        last_T_submap_cam_ = last_T;
        closeCurrentSubmap();
        current_ = std::move(next);
        last_T_submap_cam_ = Eigen::Isometry3d::Identity();
        started = true;
      } else {
        closeCurrentSubmap();
      }
    }
  }
  if (!pending_.empty()) flushPending(false);
  if (!current_) {
    startSubmap(frame, T_world_cam);
    started = true;
  }
  return {current_->model.get(), current_->T_world_submap_odometry, started};
}

void SlamBackend::addFrame(const RgbdFrame& frame, const Eigen::Isometry3d& T_world_cam, double tracking_ms, bool fused,
                           UnconfirmedMotion unconfirmed) {
  addFrame(std::make_shared<const RgbdFrame>(frame), T_world_cam, tracking_ms, fused, unconfirmed);
}

void SlamBackend::addFrame(std::shared_ptr<const RgbdFrame> shared, const Eigen::Isometry3d& T_world_cam,
                           double tracking_ms, bool fused, UnconfirmedMotion unconfirmed) {
  if (!shared) fail("backend: addFrame of a null frame");
  const RgbdFrame& frame = *shared;
  if (!(unconfirmed.translation >= 0.0 && std::isfinite(unconfirmed.translation) && unconfirmed.rotation >= 0.0 &&
        std::isfinite(unconfirmed.rotation)))
    fail("backend: frame {} has an invalid unconfirmed motion ({} m, {} rad)", frame.index, unconfirmed.translation,
         unconfirmed.rotation);
  const Timer timer;
  const OpenSubmap open = openSubmapFor(frame, T_world_cam);
  Submap& s = *current_;
  if (options_.unconfirmed_sigma_scale == 0.0) unconfirmed = {};  // off: the drift model only
  // The edge into a sub-map spans the previous sub-map's frames after its first, and this sub-map's first frame.
  unconfirmed_variance_.translation += unconfirmed.translation * unconfirmed.translation;
  unconfirmed_variance_.rotation += unconfirmed.rotation * unconfirmed.rotation;
  if (s.frame_indices.empty()) {
    s.lost_before = rejected_since_accepted_;
    s.unconfirmed_variance_translation = unconfirmed_variance_.translation;
    s.unconfirmed_variance_rotation = unconfirmed_variance_.rotation;
    s.first_unconfirmed = unconfirmed.any();
    unconfirmed_variance_ = {};
  } else if (unconfirmed.any()) {
    s.follows_next_from = s.frame_indices.size();
  }
  rejected_since_accepted_ = false;
  const Eigen::Isometry3d T_submap_cam = open.T_world_submap.inverse() * T_world_cam;
  if (!s.T_submap_cam.empty()) {
    const Eigen::Isometry3d step = s.T_submap_cam.back().inverse() * T_submap_cam;
    s.path_length += step.translation().norm();
    s.path_rotation += so3::angle(step.linear());
  }
  s.frame_indices.push_back(frame.index);
  s.timestamps.push_back(frame.timestamp);
  s.T_submap_cam.push_back(T_submap_cam);
  if (!fused && options_.sync) {
    const Timer fusion;
    s.model->integrate(frame, T_submap_cam);
    fusion_ms_.add(fusion.elapsedMs());
  } else if (!fused) {
    {
      const std::lock_guard lock(fusion_mutex_);
      ++fusions_queued_;
    }
    // Waits only while the fusion handler is queue_capacity frames behind.
    if (!fusion_queue_.push({current_, shared, T_submap_cam})) rethrowIfFailed();
  }
  last_frame_ = std::move(shared);
  last_T_submap_cam_ = T_submap_cam;
  tracking_ms_.add(tracking_ms);
  frontend_ms_.add(tracking_ms + timer.elapsedMs());
}

void SlamBackend::addRejectedFrame(int index, double timestamp, const Eigen::Isometry3d& T_world_cam, double tracking_ms) {
  if (finished_) fail("backend: addRejectedFrame after finish");
  if (!finitePose(T_world_cam)) fail("backend: frame {} has a non-finite or non-rigid pose", index);
  rethrowIfFailed();
  if (!current_) fail("backend: the first frame (frame {}) cannot be a rejected one", index);
  const Timer timer;
  Submap& s = *current_;
  rejected_since_accepted_ = true;
  s.frame_indices.push_back(index);
  s.timestamps.push_back(timestamp);
  s.T_submap_cam.push_back(s.T_world_submap_odometry.inverse() * T_world_cam);
  tracking_ms_.add(tracking_ms);
  frontend_ms_.add(tracking_ms + timer.elapsedMs());
}

Matrix6d SlamBackend::floorCovariance(double sigma_t, double sigma_r_deg) const {
  Matrix6d c = Matrix6d::Zero();
  c.diagonal().head<3>().setConstant(sigma_t * sigma_t);
  c.diagonal().tail<3>().setConstant(std::pow(sigma_r_deg * kDeg, 2));
  return c;
}

Matrix6d SlamBackend::registrationInformation(const Matrix6d& information) const {
  const Matrix6d cov = symmetricInverse(information) + floorCovariance(options_.registration_sigma_floor_translation,
                                                                       options_.registration_sigma_floor_rotation_deg);
  return symmetricInverse(cov);
}

Matrix6d SlamBackend::driftCovariance(const Submap& s) const {
  Matrix6d c = floorCovariance(options_.odometry_sigma_floor_translation, options_.odometry_sigma_floor_rotation_deg);
  c.diagonal().head<3>().array() += std::pow(options_.odometry_sigma_translation, 2) * s.path_length;
  c.diagonal().tail<3>().array() += std::pow(options_.odometry_sigma_rotation_deg * kDeg, 2) * s.path_rotation;
  return c;
}

SlamBackend::RegisteredSubmap SlamBackend::registrationStep(std::shared_ptr<Submap> submap) {
  submap->model->onClosed();  // no more fusion: the model may move its data out of RAM (off the front-end's thread)
  const Timer timer;
  RegisteredSubmap out;
  out.first_cloud = std::make_shared<const RegistrationCloud>(makeBackendCloud(submap->first.frame, camera_, options_));
  out.first_view =
      std::make_shared<const CompactView>(makeCompactView(submap->first.frame, camera_, options_.view_factor));
  const bool single_frame = submap->frame_indices.size() == 1;
  if (previous_) {
    // Sect. III-2/3: T_{i,i+1} = T_i1 (first -> last frame of sub-map i, from the front-end) * T_i2 (the motion from
    // the last frame of i to the first frame of i+1), with the covariance of T_i2 plus the drift model of T_i1.
    // T_i2 is the front-end's motion, fused with a registration of the two frames where that is asked for.
    const Eigen::Isometry3d& T_prev_last = previous_->last.T_submap_cam;
    const Eigen::Isometry3d T_last_first_odometry =
        (previous_->T_world_submap_odometry * T_prev_last).inverse() * submap->T_world_submap_odometry;
    const SequentialRegistration mode = options_.sequential_registration;
    const bool register_handover = mode == SequentialRegistration::Always ||
                                   (mode == SequentialRegistration::AfterLoss && submap->lost_before);
    // The information of the odometry's frame-to-frame motion: the whole edge's without a registration.
    const Matrix6d I_odo = symmetricInverse(floorCovariance(options_.frame_sigma_translation,
                                                            options_.frame_sigma_rotation_deg));
    Eigen::Isometry3d T_last_first = T_last_first_odometry;
    Matrix6d I_last_first = I_odo;
    if (register_handover) {
      if (!previous_last_cloud_)
        previous_last_cloud_ =
            std::make_shared<const RegistrationCloud>(makeBackendCloud(previous_last_frame_, camera_, options_));
      const RegistrationResult r =
          registerClouds(*out.first_cloud, *previous_last_cloud_, T_last_first_odometry, options_.registration);
      ++sequential_registrations_;
      out.registration_valid = r.valid && r.inlier_ratio >= options_.min_inlier_ratio && finitePose(r.T_target_source);
      // Fuse the registration with the odometry's frame-to-frame motion (a Gaussian product in the left tangent
      // space at the odometry): d = (I_odo + I_reg)^-1 I_reg log(T_reg T_odo^-1), T = exp(d) T_odo, information
      // I_odo + I_reg.
      if (out.registration_valid) {
        const Vector6d d_reg = se3::log(r.T_target_source * T_last_first_odometry.inverse());
        const Matrix6d I_reg = registrationInformation(r.information);
        I_last_first = I_odo + I_reg;
        T_last_first = se3::exp(I_last_first.ldlt().solve(I_reg * d_reg)) * T_last_first_odometry;
      } else {
        ++registration_failures_;
        spdlog::debug("backend: sub-map {} -> {} registration failed ({}); using odometry", previous_->id, submap->id,
                      r.valid ? "low inlier ratio" : r.failure);
      }
    }
    PoseGraphEdge edge;
    edge.from = previous_->id;
    edge.to = submap->id;
    edge.kind = EdgeKind::Sequential;
    edge.T_from_to = T_prev_last * T_last_first;
    Matrix6d cov = driftCovariance(*previous_) + rightCovariance(T_prev_last, edge.T_from_to, I_last_first);
    // Issue 17: a recovery that nothing confirmed (TrackingResult::unconfirmed) may be wrong by as much as it left
    // the motion prior; a loop then corrects this edge instead of bending the whole chain.
    const double k2 = options_.unconfirmed_sigma_scale * options_.unconfirmed_sigma_scale;
    cov.diagonal().head<3>().array() += k2 * submap->unconfirmed_variance_translation;
    cov.diagonal().tail<3>().array() += k2 * submap->unconfirmed_variance_rotation;
    edge.information = symmetricInverse(cov);
    if (!edge.information.allFinite()) fail("backend: non-finite information for edge {} -> {}", edge.from, edge.to);
    out.edge = edge;
  }
  // The previous sub-map's frames are no longer needed by this handler; the images stay with the sub-map, but for
  // the last frame, which the next hand-over may register (its cloud is made then, if it is).
  previous_ = submap;
  previous_last_cloud_ = single_frame ? out.first_cloud : nullptr;
  previous_last_frame_ = single_frame ? RgbdFrame{} : std::move(submap->last.frame);
  out.submap = std::move(submap);
  registration_ms_.add(timer.elapsedMs());
  return out;
}

void SlamBackend::injectLoop(const PoseGraphEdge& edge) {
  std::lock_guard lock(inject_mutex_);
  injected_.push_back(edge);
}

void SlamBackend::graphStep(RegisteredSubmap item) {
  const int id = item.submap->id;
  if (id != int(graph_.T_world_node.size())) fail("backend: sub-map {} arrived out of order", id);
  if (item.edge) {
    graph_.T_world_node.push_back(graph_.T_world_node.at(item.edge->from) * item.edge->T_from_to);
    graph_.edges.push_back(*item.edge);
    loop_record_of_edge_.push_back(kNoRecord);
  } else {
    graph_.T_world_node.push_back(item.submap->T_world_submap_odometry);
  }
  submaps_.push_back(item.submap);
  first_clouds_.push_back(item.first_cloud);
  first_views_.push_back(item.first_view);
  // The images of the sub-map's first and last frames have served their registrations; the clouds stay.
  bool added_loop = false;
  {
    std::lock_guard lock(inject_mutex_);
    for (const PoseGraphEdge& e : injected_) {
      if (e.from >= int(graph_.T_world_node.size()) || e.to >= int(graph_.T_world_node.size())) continue;
      PoseGraphEdge edge = e;
      edge.kind = EdgeKind::Loop;
      unapplied_loops_.push_back(graph_.edges.size());
      graph_.edges.push_back(edge);
      LoopRecord rec;
      rec.from = e.from;
      rec.to = e.to;
      rec.accepted = true;
      rec.reason = "injected";
      rec.T_from_to = e.T_from_to;
      loops_.push_back(rec);
      loop_record_of_edge_.push_back(loops_.size() - 1);
      added_loop = true;
    }
    injected_.erase(std::remove_if(injected_.begin(), injected_.end(),
                                   [&](const PoseGraphEdge& e) {
                                     return e.from < int(graph_.T_world_node.size()) &&
                                            e.to < int(graph_.T_world_node.size());
                                   }),
                    injected_.end());
  }

  // Sect. III-4: candidates are the nodes, except the most recent ones, within the distance and angle thresholds of
  // the new node (current estimates); each is verified by registering the two sub-maps' first frames.
  const Timer search;
  const Eigen::Isometry3d& T_world_new = graph_.T_world_node.back();
  std::vector<std::pair<double, int>> candidates;
  for (int j = 0; j + options_.loop_exclude_recent < id; ++j) {
    const Eigen::Isometry3d T_j_new = graph_.T_world_node[j].inverse() * T_world_new;
    const double distance = T_j_new.translation().norm();
    if (distance < options_.loop_distance && so3::angle(T_j_new.linear()) < options_.loop_angle_deg * kDeg)
      candidates.push_back({distance, j});
  }
  std::sort(candidates.begin(), candidates.end());
  RegistrationOptions loop_registration = options_.registration;
  loop_registration.alpha = options_.loop_alpha;
  if (int(candidates.size()) > options_.loop_max_candidates) candidates.resize(options_.loop_max_candidates);
  for (const auto& [distance, j] : candidates) {
    const Eigen::Isometry3d T_j_new_init = graph_.T_world_node[j].inverse() * T_world_new;
    // The seed carries the drift since node j, mostly a rotation: besides the current estimate, also start from it
    // turned about the new camera's vertical (y) axis, and keep the result with the most inliers (then lowest rmse).
    auto registerLoop = [&](const Eigen::Isometry3d& T_init) {
      return options_.loop_overlap_margin >= 0
                 ? registerOverlap(*item.first_cloud, *first_clouds_[j], T_init, camera_, loop_registration,
                                   options_.loop_overlap_margin)
                 : registerClouds(*item.first_cloud, *first_clouds_[j], T_init, loop_registration);
    };
    RegistrationResult r = registerLoop(T_j_new_init);
    int starts = 1;
    // Most candidates of a revisit are registered tightly from the estimate already (on the palindromes of
    // docs/backend.md, a turned start won 0 of 54 times over a first result pairing >= 99 % of the landmarks, 3 of
    // 21 times by < 0.1 % more pairs on a 789-frame revisit, none changing a loop): the four more registrations
    // (~60 ms each) are then skipped.
    const bool tight = r.valid && finitePose(r.T_target_source) && r.inlier_ratio >= options_.loop_seed_skip_inlier_ratio;
    for (int k = 1; k <= (tight ? 0 : options_.loop_seed_turns); ++k)
      for (const double sign : {-1.0, 1.0}) {
        ++starts;
        Vector6d turn = Vector6d::Zero();
        turn[4] = sign * k * options_.loop_seed_turn_deg * kDeg;
        const RegistrationResult alt = registerLoop(T_j_new_init * se3::exp(turn));
        if (!alt.valid || !finitePose(alt.T_target_source)) continue;
        if (!r.valid || alt.inlier_ratio > r.inlier_ratio + 1e-9 ||
            (std::abs(alt.inlier_ratio - r.inlier_ratio) <= 1e-9 && alt.rmse < r.rmse))
          r = alt;
      }
    LoopRecord rec;
    rec.from = j;
    rec.to = id;
    rec.starts = starts;
    rec.inlier_ratio = r.inlier_ratio;
    rec.rmse = r.rmse;
    rec.T_from_to = r.T_target_source;
    const auto [sigma_t, sigma_r] = r.valid ? largestSigmas(r.information)
                                            : std::pair{std::numeric_limits<double>::infinity(),
                                                        std::numeric_limits<double>::infinity()};
    rec.sigma_translation = sigma_t;
    rec.sigma_rotation_deg = sigma_r;
    if (!r.valid || !finitePose(r.T_target_source))
      rec.reason = "registration failed: " + r.failure;
    else if (r.inlier_ratio < options_.loop_min_inlier_ratio)
      rec.reason = fmt::format("inlier ratio {:.3f} < {:.3f}", r.inlier_ratio, options_.loop_min_inlier_ratio);
    else if (r.rmse > options_.loop_max_rmse)
      rec.reason = fmt::format("rmse {:.4f} m > {:.4f} m", r.rmse, options_.loop_max_rmse);
    else if ((r.T_target_source.translation() - T_j_new_init.translation()).norm() > options_.loop_max_correction)
      rec.reason = fmt::format("correction {:.3f} m > {:.3f} m",
                               (r.T_target_source.translation() - T_j_new_init.translation()).norm(),
                               options_.loop_max_correction);
    else if (!(sigma_t <= options_.loop_max_sigma_translation))
      rec.reason = fmt::format("translation sigma {:.4f} m > {:.4f} m", sigma_t, options_.loop_max_sigma_translation);
    else if (!(sigma_r <= options_.loop_max_sigma_rotation_deg))
      rec.reason = fmt::format("rotation sigma {:.3f} deg > {:.3f} deg", sigma_r, options_.loop_max_sigma_rotation_deg);
    else
      rec.accepted = true;
    if (r.valid && finitePose(r.T_target_source) && options_.loop_check_views && item.first_view &&
        first_views_[j]) {
      // Issue 17: the registration's own rmse / covariance do not tell a slide along a wall from the truth; the two
      // views must agree once aligned (depth test both ways, no surface in seen-through space, grey correlation).
      rec.views = viewConsistency(*item.first_view, *first_views_[j], r.T_target_source,
                                  options_.loop_consistency_tolerance, options_.loop_consistency_tolerance_quadratic);
      rec.views_checked = true;
      const ViewConsistency& v = rec.views;
      if (!rec.accepted) {
      } else if (v.overlap < options_.loop_min_overlap)
        rec.accepted = false, rec.reason = fmt::format("view overlap {:.3f} < {:.3f}", v.overlap, options_.loop_min_overlap);
      else if (v.consistent < options_.loop_min_consistent)
        rec.accepted = false,
        rec.reason = fmt::format("consistent depth {:.3f} < {:.3f}", v.consistent, options_.loop_min_consistent);
      else if (v.free_space > options_.loop_max_free_space)
        rec.accepted = false,
        rec.reason = fmt::format("free-space violation {:.3f} > {:.3f}", v.free_space, options_.loop_max_free_space);
      else if (v.ncc > -1.5 && options_.loop_min_ncc >= -1 && v.ncc < options_.loop_min_ncc)
        rec.accepted = false, rec.reason = fmt::format("grey NCC {:.3f} < {:.3f}", v.ncc, options_.loop_min_ncc);
    }
    if (rec.accepted) {
      PoseGraphEdge edge;
      edge.from = j;
      edge.to = id;
      edge.kind = EdgeKind::Loop;
      edge.T_from_to = r.T_target_source;
      // The loop's own floor (not the sequential one): loops are what pulls the drifted chain back.
      const Matrix6d cov = options_.loop_covariance_scale *
                               rightCovariance(Eigen::Isometry3d::Identity(), edge.T_from_to, r.information) +
                           floorCovariance(options_.loop_sigma_floor_translation,
                                           options_.loop_sigma_floor_rotation_deg);
      edge.information = symmetricInverse(cov);
      // Issue 17: a loop that agrees with the graph's estimate within its own noise confirms it and carries no
      // correction, only its measurement noise (on real data heavy-tailed: 1-6 cm); with a front-end whose odometry
      // does not drift like a random walk (the tracker's global volume ties the way back to the way out) such
      // loops only added that noise. It is kept in the graph, inactive, and reported.
      rec.innovation_chi2 = edgeChi2(graph_, edge);
      if (rec.innovation_chi2 < options_.loop_min_innovation_chi2) {
        edge.active = false;
        edge.witness = options_.gate.witnesses;
        rec.confirming = true;
        rec.reason = fmt::format("confirms the graph: innovation chi2 {:.2f} < {:.2f} (not used)",
                                 rec.innovation_chi2, options_.loop_min_innovation_chi2);
      }
      if (edge.active) unapplied_loops_.push_back(graph_.edges.size());
      graph_.edges.push_back(edge);
      loops_.push_back(rec);
      loop_record_of_edge_.push_back(loops_.size() - 1);
      added_loop = added_loop || edge.active;
    } else {
      loops_.push_back(rec);
    }
  }
  loop_search_ms_.add(search.elapsedMs());
  if (added_loop && options_.optimise_on_loop) optimise("loop");
  // Free the sub-map's images: the first/last frames are only needed for the registrations done by now.
  item.submap->first.frame = {};
  item.submap->last.frame = {};
  latency_ms_.add(clock_.elapsedMs() - item.submap->closed_at_ms);
}

void SlamBackend::optimise(const char* when) {
  ConsistentOptimisationReport rep;
  if (options_.gate.enabled) {
    rep = optimizePoseGraphConsistent(graph_, options_.optimizer, options_.gate);
  } else {
    rep.optimisation = optimizePoseGraph(graph_, options_.optimizer);
    rep.applied = true;
  }
  optimisation_ms_.add(rep.optimisation.ms);
  const auto loopOf = [&](std::size_t k) {
    return loop_record_of_edge_[k] == kNoRecord ? nullptr : &loops_[loop_record_of_edge_[k]];
  };
  if (rep.applied) {
    for (std::size_t k : rep.optimisation.deactivated)
      if (LoopRecord* l = loopOf(k)) {
        l->deactivated = true;
        l->reason += fmt::format("{}an outlier of the optimisation: chi2 > {:.1f} after it",  // after "injected"
                                 l->reason.empty() ? "" : "; ", options_.optimizer.outlier_chi2);
      }
    for (std::size_t k : rep.gate_dropped)
      if (LoopRecord* l = loopOf(k)) {
        l->deactivated = true;
        l->reason = "dropped by the consistency gate: " + rep.reason;
      }
  } else {
    // A rejected optimisation left the graph as it was: the loops added since the last applied one are what it
    // could not take, so they are rejected, and the poses keep the loops they were optimised with.
    for (std::size_t k : unapplied_loops_)
      if (LoopRecord* l = loopOf(k); l && graph_.edges[k].active) {
        graph_.edges[k].active = false;
        l->deactivated = true;
        l->reason = "rejected by the consistency gate: " + rep.reason;
      }
  }
  unapplied_loops_.clear();
  rep.reason = rep.applied && rep.gate_dropped.empty() ? "" : rep.reason;
  optimisations_.push_back(rep.optimisation);
  gate_reports_.push_back(rep);
  (void)when;
}

void SlamBackend::registrationLoop() {
  try {
    while (auto submap = submap_queue_.pop()) {
      if (!registered_queue_.push(registrationStep(std::move(*submap)))) break;
    }
  } catch (...) {
    {
      std::lock_guard lock(error_mutex_);
      if (!error_) error_ = std::current_exception();
    }
    submap_queue_.close();
  }
  registered_queue_.close();
}

void SlamBackend::graphLoop() {
  try {
    while (auto item = registered_queue_.pop()) graphStep(std::move(*item));
  } catch (...) {
    {
      std::lock_guard lock(error_mutex_);
      if (!error_) error_ = std::current_exception();
    }
    registered_queue_.close();
    submap_queue_.close();
  }
}

TriangleMesh BackendResult::mapMesh() const { return fused_volume ? fused_volume->extractMesh() : mesh; }

BackendResult SlamBackend::finish() {
  if (finished_) fail("backend: finish called twice");
  finished_ = true;
  rethrowIfFailed();
  if (current_) closeCurrentSubmap();
  fusion_queue_.close();
  if (fusion_thread_.joinable()) fusion_thread_.join();
  flushPending(true);
  submap_queue_.close();
  if (registration_thread_.joinable()) registration_thread_.join();
  if (graph_thread_.joinable()) graph_thread_.join();
  rethrowIfFailed();

  BackendResult result;
  // Sect. III-4 / V: the map is optimised once more when all loops are known.
  if (!graph_.T_world_node.empty()) optimise("final");
  for (std::size_t k = 0; k < graph_.edges.size(); ++k)
    if (!graph_.edges[k].active && loop_record_of_edge_[k] != kNoRecord && !loops_[loop_record_of_edge_[k]].confirming)
      loops_[loop_record_of_edge_[k]].deactivated = true;

  for (std::size_t i = 0; i < submaps_.size(); ++i) {
    const Submap& s = *submaps_[i];
    result.submap_first_frame.push_back(result.trajectory.size());
    // After an unconfirmed recovery inside the sub-map the odometry is continuous up to the next sub-map's first
    // frame only: those frames are placed relative to that node (whose edge took the recovery's error).
    const std::size_t follow_from = i + 1 < submaps_.size() && !submaps_[i + 1]->first_unconfirmed
                                        ? s.follows_next_from
                                        : s.T_submap_cam.size();
    Eigen::Isometry3d T_world_submap = graph_.T_world_node[i];
    for (std::size_t k = 0; k < s.T_submap_cam.size(); ++k) {
      if (k == follow_from)
        T_world_submap =
            graph_.T_world_node[i + 1] * submaps_[i + 1]->T_world_submap_odometry.inverse() * s.T_world_submap_odometry;
      result.trajectory.push_back({s.timestamps[k], T_world_submap * s.T_submap_cam[k]});
    }
  }
  const Timer map_timer;
  std::size_t model_bytes = 0;
  // Issue 17: the map follows the graph. TSDF sub-maps are resampled at their optimised poses into one volume
  // (overlaps averaged into one surface) and meshed once; other models are overlaid.
  std::vector<const TsdfSubmapModel*> tsdf_models;
  for (const auto& s : submaps_)
    if (const auto* m = dynamic_cast<const TsdfSubmapModel*>(s->model.get())) tsdf_models.push_back(m);
  const bool fuse = options_.fuse_submaps && !submaps_.empty() && tsdf_models.size() == submaps_.size();
  std::size_t fused_voxels = 0;
  if (fuse) {
    auto global = std::make_shared<TsdfVolume>(tsdf_models.front()->volume().options());
    for (std::size_t i = 0; i < submaps_.size(); ++i) {
      fused_voxels +=
          fuseVolumeInto(tsdf_models[i]->volume(), graph_.T_world_node[i] * tsdf_models[i]->volumePose(), *global);
      model_bytes += submaps_[i]->model->memoryBytes();
      // The fused blocks leave the active table, so the volume's memory budget can send them to disk while the
      // next sub-maps are fused (meshing reads every tier). Not when the tracker tracked the sub-maps: the run's
      // views are then ray-cast in this volume, which sees the active table only.
      if (!options_.track_submap && i + 1 < submaps_.size()) global->swapOutAll(BlockTier::Host);
    }
    // The cloud is the mesh's vertices down-sampled, extracted slab by slab: neither the whole mesh nor the full
    // cloud is in memory (issue 13, bounded memory: extracting the whole mesh for it was the run's peak RSS, 298
    // against 252 MB in the frame loop on tum_fr1_rpy_100). mesh.ply is streamed from the volume in writeOutputs.
    result.cloud = global->extractMeshCloud(options_.cloud.voxel_size);
    result.fused_volume = std::move(global);
  } else {
    PointCloud cloud;
    for (std::size_t i = 0; i < submaps_.size(); ++i) {
      submaps_[i]->model->appendCloud(graph_.T_world_node[i], cloud);
      submaps_[i]->model->appendMesh(graph_.T_world_node[i], result.mesh);
      model_bytes += submaps_[i]->model->memoryBytes();
    }
    result.cloud = cloud.points.empty() ? std::move(cloud) : voxelDownsample(cloud, options_.cloud.voxel_size);
  }
  TimingStats map_ms;
  map_ms.add(map_timer.elapsedMs());

  std::size_t accepted = 0, rejected = 0, deactivated = 0, confirming = 0;
  nlohmann::json loops = nlohmann::json::array();
  for (const LoopRecord& l : loops_) {
    accepted += l.accepted && !l.deactivated && !l.confirming;
    rejected += !l.accepted;
    deactivated += l.accepted && l.deactivated;
    confirming += l.accepted && l.confirming;
    nlohmann::json j = {{"from", l.from}, {"to", l.to}, {"accepted", l.accepted && !l.deactivated && !l.confirming},
                        {"verified", l.accepted}, {"confirming", l.confirming}, {"innovation_chi2", l.innovation_chi2},
                        {"inlier_ratio", l.inlier_ratio}, {"rmse", l.rmse}, {"starts", l.starts}};
    if (std::isfinite(l.sigma_translation)) j["sigma_translation"] = l.sigma_translation;
    if (std::isfinite(l.sigma_rotation_deg)) j["sigma_rotation_deg"] = l.sigma_rotation_deg;
    if (!l.reason.empty()) j["reason"] = l.reason;
    if (l.deactivated) j["deactivated_by_optimisation"] = true;
    if (l.views_checked)
      j["views"] = {{"overlap", l.views.overlap}, {"consistent", l.views.consistent},
                    {"free_space", l.views.free_space}, {"ncc", l.views.ncc}, {"pairs", l.views.pairs}};
    loops.push_back(j);
  }
  nlohmann::json opt = nlohmann::json::array();
  std::size_t not_applied = 0;
  for (const auto& g : gate_reports_) {
    const PoseGraphReport& r = g.optimisation;
    not_applied += !g.applied;
    nlohmann::json o = {{"ms", r.ms}, {"iterations", r.iterations}, {"rounds", r.rounds}, {"converged", r.converged},
                        {"initial_cost", r.initial_cost}, {"final_cost", r.final_cost},
                        {"deactivated_edges", r.deactivated}, {"applied", g.applied},
                        {"gate_dropped_edges", g.gate_dropped}, {"gate_rounds", g.rounds},
                        {"loop_chi2_before", g.loop_chi2_before}, {"loop_chi2_after", g.loop_chi2_after},
                        {"max_sequential_chi2", g.max_sequential_chi2}, {"max_witness_chi2", g.max_witness_chi2}};
    if (!g.reason.empty()) o["reason"] = g.reason;
    opt.push_back(o);
  }
  result.report = {
      {"mode", options_.sync ? "sync" : "threads"},
      {"submaps", submaps_.size()},
      {"graph", {{"nodes", graph_.T_world_node.size()}, {"edges", graph_.edges.size()},
                 {"loop_edges_active", accepted}}},
      {"sequential_registration", toString(options_.sequential_registration)},
      {"sequential_registrations", sequential_registrations_},
      {"sequential_registration_failures", registration_failures_},
      {"loops", {{"candidates", loops_.size()}, {"accepted", accepted}, {"rejected_by_verification", rejected},
                 {"rejected_by_optimisation", deactivated},
                 {"confirming_not_used", confirming}, {"list", loops}}},
      {"optimisations", opt},
      {"optimisations_not_applied", not_applied},
      {"timing",
       {{"note", "seed 002 Table II: tracking per frame, fusion per frame, front-end = both, registration per "
                 "sub-map pair (clouds + NICP), loop search per node (candidates + verification), optimisation "
                 "per run, map creation once"},
        {"tracking", tracking_ms_.toJson()},
        {"fusion", fusion_ms_.toJson()},
        {"submap_seed", seed_ms_.toJson()},
        {"frontend", frontend_ms_.toJson()},
        {"registration", registration_ms_.toJson()},
        {"loop_search", loop_search_ms_.toJson()},
        {"optimisation", optimisation_ms_.toJson()},
        {"map_creation", map_ms.toJson()}}},
      {"queues",
       {{"capacity", options_.queue_capacity},
        {"submap_queue", {{"max_length", submap_queue_.maxSize()}, {"mean_length_at_push", submap_queue_.meanSizeAtPush()},
                          {"pushes", submap_queue_.pushes()}}},
        {"registered_queue", {{"max_length", registered_queue_.maxSize()},
                              {"mean_length_at_push", registered_queue_.meanSizeAtPush()},
                              {"pushes", registered_queue_.pushes()}}},
        {"pending",
         {{"note", "closed sub-maps waiting on the front-end side while the sub-map queue was full"},
          {"max_length", max_pending_},
          {"deferred_pushes", deferred_pushes_}}}}},
      {"latency", latency_ms_.toJson()},
      {"map", {{"model", submaps_.empty() ? "" : submaps_.front()->model->name()},
               {"fused", fuse},
               {"fused_voxel_updates", fused_voxels},
               {"points", result.cloud.points.size()},
               {"model_memory_mb", double(model_bytes) / (1024.0 * 1024.0)}}}};
  result.report["latency"]["note"] =
      "per sub-map: from its closure by the front-end to the end of its loop search (and optimisation)";
  result.graph = graph_;
  result.loops = loops_;
  result.submaps = submaps_.size();
  return result;
}

}  // namespace rgbdslam
