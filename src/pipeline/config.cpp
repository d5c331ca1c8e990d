// Configuration <-> JSON/YAML. Each options struct has ONE key table (bind* below): the same function writes
// the struct to JSON (run.json, --print-config) and reads it back (YAML, JSON), so keys, defaults and parsing
// cannot drift apart. docs/configuration.md documents every key; tests/test_config.cpp checks both directions.
#include "rgbdslam/pipeline/config.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <functional>
#include <limits>
#include <set>

#include "rgbdslam/core/error.h"
#include "rgbdslam/odometry/tracking_health.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/pipeline/slam_backend_runner.h"

namespace rgbdslam {
namespace {

using nlohmann::json;

/// Binds struct fields to JSON keys in one direction or the other: writing (struct -> JSON) or reading
/// (JSON -> struct, every key required: the YAML reader merges the file over the defaults first).
class Keys {
 public:
  static Keys writer(json& out, std::string path = "") { return Keys(nullptr, &out, std::move(path)); }
  static Keys reader(const json& in, std::string path = "") { return Keys(&in, nullptr, std::move(path)); }

  /// A field stored as it is written.
  template <class T>
  void operator()(const char* key, T& field) {
    if (in_) {
      try {
        at(key).get_to(field);
      } catch (const json::exception& e) {
        fail("{}: {}", where(key), e.what());
      }
    } else {
      (*out_)[key] = field;
    }
  }
  /// A field written through `to` and read back through `from` (units, enums, sentinels).
  template <class T, class To, class From>
  void convert(const char* key, T& field, To to, From from) {
    if (in_) {
      try {
        field = from(at(key));
      } catch (const json::exception& e) {
        fail("{}: {}", where(key), e.what());
      }
    } else {
      (*out_)[key] = to(field);
    }
  }
  /// An angle kept in radians, written in degrees (key ends in _deg).
  template <class T>
  void degrees(const char* key, T& radians) {
    convert(
        key, radians, [](T r) { return double(r) * 180.0 / M_PI; },
        [](const json& j) { return T(j.get<double>() * M_PI / 180.0); });
  }
  /// A nested map.
  template <class F>
  void section(const char* key, F&& body) {
    if (in_) {
      Keys sub(&at(key), nullptr, where(key));
      body(sub);
    } else {
      Keys sub(nullptr, &(*out_)[key], where(key));
      body(sub);
    }
  }

 private:
  Keys(const json* in, json* out, std::string path) : in_(in), out_(out), path_(std::move(path)) {}
  std::string where(const char* key) const { return path_.empty() ? key : path_ + "." + key; }
  const json& at(const char* key) const {
    if (!in_->is_object() || !in_->contains(key)) fail("configuration: '{}' is missing", where(key));
    return in_->at(key);
  }
  const json* in_;
  json* out_;
  std::string path_;
};

template <class E>
auto enumKey(std::string (*to)(E), E (*parse)(const std::string&)) {
  return std::pair{[to](E e) { return to(e); }, [parse](const json& j) { return parse(j.get<std::string>()); }};
}

// ---- one key table per options struct

void bind(Keys& k, BilateralOptions& o) {
  k("radius", o.radius);
  k("sigma_space", o.sigma_space);
  k("sigma_depth", o.sigma_depth);
}

void bind(Keys& k, PyramidOptions& o) {
  k("levels", o.levels);
  k("max_depth_jump", o.max_depth_jump);
  k("min_depth", o.min_depth);
  k("max_depth", o.max_depth);
  k.section("bilateral", [&](Keys& s) { bind(s, o.bilateral); });
}

void bind(Keys& k, ProjectiveIcpOptions& o) {
  k("iterations", o.iterations);
  k("max_distance", o.max_distance);
  k("max_normal_angle_deg", o.max_normal_angle_deg);
  k("stop_translation", o.stop_translation);
  k("stop_rotation_deg", o.stop_rotation_deg);
  k("min_inliers", o.min_inliers);
  k("min_eigenvalue", o.min_eigenvalue);
  k("huber_delta", o.huber_delta);
  k("depth_weight_power", o.depth_weight_power);
  k("finest_level_stride", o.finest_level_stride);
  k("level_strides", o.level_strides);
  k("photometric_huber", o.photometric_huber);
  k("photometric_levels", o.photometric_levels);
  // photometric_weight is tracker.mapping.photometric_weight (the tsdf tracker sets it; no other tracker has
  // the model colour the term needs).
}

/// The landmark ICP family's options (tracker.registration.*; the back-end's registration has its own keys).
void bind(Keys& k, RegistrationOptions& o) {
  k("search_representatives", o.search_options.representatives);
  k("search_overlap", o.search_options.overlap);
  k("alpha", o.alpha);
  k("photogeometric_unit", o.photogeometric_unit);
  // 0 = off (infinity inside: JSON has no infinity).
  k.convert(
      "delta", o.delta, [](float d) { return std::isfinite(d) ? double(d) : 0.0; },
      [](const json& j) {
        const double d = j.get<double>();
        return d > 0.0 ? float(d) : d == 0.0 ? std::numeric_limits<float>::infinity() : float(d);
      });
  k("max_distance", o.max_distance);
  k.degrees("max_normal_angle_deg", o.max_normal_angle);
  k("max_iterations", o.max_iterations);
  k("min_translation_step", o.min_translation_step);
  k.degrees("min_rotation_step_deg", o.min_rotation_step);
  const auto [kernel_to, kernel_from] = enumKey<RobustKernel>(&toString, &parseRobustKernel);
  k.convert("kernel", o.kernel, kernel_to, kernel_from);
  k("kernel_scale", o.kernel_scale);
  k("gicp_epsilon", o.gicp_epsilon);
  k("nicp_normal_weight", o.nicp_normal_weight);
  k("nicp_max_curvature_ratio", o.nicp_max_curvature_ratio);
  k("min_inliers", o.min_inliers);
  k("min_eigenvalue_ratio", o.min_eigenvalue_ratio);
  k("lm_initial_lambda", o.lm_initial_lambda);
}

void bind(Keys& k, MappingOptions& o) {
  auto& v = o.volume;
  k("voxel_size", v.voxel_size);
  k("truncation", v.truncation);
  k("max_weight", v.max_weight);
  k("min_depth", v.min_depth);
  k("max_depth", v.max_depth);
  k("allocation_stride", v.allocation_stride);
  k("integrate_colour", v.integrate_colour);
  k("inactive_frames", v.inactive_frames);
  k("memory_budget_mb", v.memory_budget_mb);
  k("spill_active", v.spill_active);
  k("swap_dir", v.swap_dir);
  k("raycast_scale", o.raycast_scale);
  k("raycast_max_depth", o.raycast_max_depth);
  k("icp_max_distance", o.icp_max_distance);
  k("icp_iterations", o.icp_iterations);
  k("icp_strides", o.icp_strides);
  k("raycast_depth_hint", o.raycast_depth_hint);
  k("recast_rotation_deg", o.recast_rotation_deg);
  k("recast_translation", o.recast_translation);
  k("photometric_weight", o.photometric_weight);
  k("render_views", o.render_views);
  k("write_mesh", o.write_mesh);
}

void bind(Keys& k, LandmarkOptions& o) {
  k("count", o.count);
  k("reference_count", o.reference_count);
  k("border_fraction", o.border_fraction);
  k("sampling", o.sampling);
  k("seed", o.seed);
  k("foreground_depth", o.foreground_depth);
}

void bind(Keys& k, ContourOptions& o) {
  k("relative_gradient_threshold", o.relative_gradient_threshold);
  k("min_length_pixels", o.min_length_pixels);
  k("max_link_jump", o.max_link_jump);
  k("sample_spacing", o.sample_spacing);
  k("max_samples", o.max_samples);
}

void bind(Keys& k, DistanceMapOptions& o) {
  k("tile_rows", o.tile_rows);
  k("tile_columns", o.tile_columns);
  k("parallel", o.parallel);
}

void bind(Keys& k, GridOptions& o) {
  k("translation_range", o.translation_range);
  k("rotation_range_deg", o.rotation_range_deg);
  k("translation_steps", o.translation_steps);
  k("rotation_steps", o.rotation_steps);
  k("refinements", o.refinements);
  k("refinement_steps", o.refinement_steps);
  k("alpha", o.alpha);
  k("max_distance", o.max_distance);
  k("bresenham", o.bresenham);
  k("simd", o.simd);
  k("prune", o.prune);
  k("level", o.level);
  k("inlier_distance", o.inlier_distance);
  k.section("contours", [&](Keys& s) { bind(s, o.contours); });
  k.section("distance_map", [&](Keys& s) { bind(s, o.distance_map); });
}

void bind(Keys& k, FeatureOptions& o) {
  k("detector", o.detector);
  k("max_features", o.max_features);
  k("ratio", o.ratio);
  k("cross_check", o.cross_check);
  k("ransac_iterations", o.ransac_iterations);
  k("inlier_threshold", o.inlier_threshold);
  k("min_inliers", o.min_inliers);
  k("min_depth", o.min_depth);
  k("max_depth", o.max_depth);
}

void bind(Keys& k, HealthOptions& o) {
  k("min_inlier_ratio", o.min_inlier_ratio);
  k("max_rmse", o.max_rmse);
  k("max_translation_std", o.max_translation_std);
  k("max_rotation_std_deg", o.max_rotation_std_deg);
  k("max_velocity_change", o.max_velocity_change);
  k("max_angular_velocity_change_deg", o.max_angular_velocity_change_deg);
}

void bind(Keys& k, RecoveryOptions& o) {
  k("enabled", o.enabled);
  k("widening", o.widening);
  k("widened_ratio", o.widened_ratio);
  k("max_refinement_translation", o.max_refinement_translation);
  k("max_refinement_rotation_deg", o.max_refinement_rotation_deg);
  k("max_failures_before_rekey", o.max_failures_before_rekey);
  k("doubt_inlier_fraction", o.doubt_inlier_fraction);
  k("doubt_window", o.doubt_window);
  k("doubt_rotation_deg", o.doubt_rotation_deg);
  k("doubt_translation", o.doubt_translation);
  k("doubt_motion_rotation_deg", o.doubt_motion_rotation_deg);
  k("doubt_motion_translation", o.doubt_motion_translation);
  k("confirm_translation", o.confirm_translation);
  k("confirm_rotation_deg", o.confirm_rotation_deg);
  k("grid_refinement_steps", o.grid_refinement_steps);
  k("tighter_rmse_factor", o.tighter_rmse_factor);
  k("tighter_inlier_fraction", o.tighter_inlier_fraction);
}

void bind(Keys& k, KalmanOptions& o) {
  k("measurement_sigma_translation", o.measurement_sigma_translation);
  k("measurement_sigma_rotation_deg", o.measurement_sigma_rotation_deg);
  k("acceleration_sigma", o.acceleration_sigma);
  k("angular_acceleration_sigma_deg", o.angular_acceleration_sigma_deg);
}

void bind(Keys& k, RobustTrackingOptions& o) {
  k.section("features", [&](Keys& s) { bind(s, o.features); });
  k.section("health", [&](Keys& s) { bind(s, o.health); });
  k.section("recovery", [&](Keys& s) { bind(s, o.recovery); });
  k.section("kalman", [&](Keys& s) { bind(s, o.kalman); });
}

void bind(Keys& k, MotionMaskOptions& o) {
  k("reference_gaps", o.reference_gaps);
  k("residual_sigmas", o.residual_sigmas);
  k("min_residual", o.min_residual);
  k("reference_window", o.reference_window);
  k("window_per_frame", o.window_per_frame);
  k("min_seed_area", o.min_seed_area);
  k("min_seed_fraction", o.min_seed_fraction);
  k("grow_step", o.grow_step);
  k("grow_band", o.grow_band);
  k("grow_margin", o.grow_margin);
  k("min_area", o.min_area);
  k("dilate_px", o.dilate_px);
  k("predict_dilate_px", o.predict_dilate_px);
  k("hog", o.hog);
  k("hog_depth_band", o.hog_depth_band);
  k("target_accel_sigma", o.target_accel_sigma);
  k("target_meas_sigma", o.target_meas_sigma);
  k("target_gate", o.target_gate);
  k("target_max_missed", o.target_max_missed);
}

void bind(Keys& k, TrackerConfig& o) {
  k("name", o.name);
  const auto [motion_to, motion_from] = enumKey<MotionModelKind>(&toString, &parseMotionModel);
  k.convert("motion_model", o.motion_model, motion_to, motion_from);
  k("min_inlier_ratio", o.min_inlier_ratio);
  k("keyframe_translation", o.keyframe_translation);
  k("keyframe_rotation_deg", o.keyframe_rotation_deg);
  k("keyframe_min_inlier_ratio", o.keyframe_min_inlier_ratio);
  k.section("pyramid", [&](Keys& s) { bind(s, o.pyramid); });
  k.section("icp", [&](Keys& s) { bind(s, o.icp); });
  k.section("registration", [&](Keys& s) { bind(s, o.registration); });
  k.section("mapping", [&](Keys& s) { bind(s, o.mapping); });
  k.section("landmarks", [&](Keys& s) { bind(s, o.landmarks); });
  k.section("grid", [&](Keys& s) { bind(s, o.grid); });
  k.section("robust", [&](Keys& s) { bind(s, o.robust); });
  k("mask_moving", o.mask_moving);
  k.section("mask", [&](Keys& s) { bind(s, o.mask); });
}

/// backend.* keeps the flat key names of its first version (registration and sub-map model options inline).
void bind(Keys& k, BackendOptions& o) {
  k("enabled", o.enabled);
  k("sync", o.sync);
  k("submap_translation", o.submap_translation);
  k("submap_rotation_deg", o.submap_rotation_deg);
  k("queue_capacity", o.queue_capacity);
  k("thread_nice", o.thread_nice);
  const auto [metric_to, metric_from] = enumKey<RegistrationMetric>(&toString, &parseRegistrationMetric);
  k.convert("metric", o.registration.metric, metric_to, metric_from);
  k("alpha", o.registration.alpha);
  k("max_distance", o.registration.max_distance);
  k("landmarks", o.landmarks.count);
  k("min_inlier_ratio", o.min_inlier_ratio);
  const auto [handover_to, handover_from] =
      enumKey<SequentialRegistration>(&toString, &parseSequentialRegistration);
  k.convert("sequential_registration", o.sequential_registration, handover_to, handover_from);
  k("registration_sigma_floor_translation", o.registration_sigma_floor_translation);
  k("registration_sigma_floor_rotation_deg", o.registration_sigma_floor_rotation_deg);
  k("frame_sigma_translation", o.frame_sigma_translation);
  k("frame_sigma_rotation_deg", o.frame_sigma_rotation_deg);
  k("unconfirmed_sigma_scale", o.unconfirmed_sigma_scale);
  k("odometry_sigma_translation", o.odometry_sigma_translation);
  k("odometry_sigma_rotation_deg", o.odometry_sigma_rotation_deg);
  k("odometry_sigma_floor_translation", o.odometry_sigma_floor_translation);
  k("odometry_sigma_floor_rotation_deg", o.odometry_sigma_floor_rotation_deg);
  k("loop_distance", o.loop_distance);
  k("loop_angle_deg", o.loop_angle_deg);
  k("loop_exclude_recent", o.loop_exclude_recent);
  k("loop_max_candidates", o.loop_max_candidates);
  k("loop_min_inlier_ratio", o.loop_min_inlier_ratio);
  k("loop_max_sigma_translation", o.loop_max_sigma_translation);
  k("loop_max_sigma_rotation_deg", o.loop_max_sigma_rotation_deg);
  k("loop_max_rmse", o.loop_max_rmse);
  k("loop_max_correction", o.loop_max_correction);
  k("loop_sigma_floor_translation", o.loop_sigma_floor_translation);
  k("loop_sigma_floor_rotation_deg", o.loop_sigma_floor_rotation_deg);
  k("loop_alpha", o.loop_alpha);
  k("loop_overlap_margin", o.loop_overlap_margin);
  k("loop_seed_turns", o.loop_seed_turns);
  k("loop_seed_turn_deg", o.loop_seed_turn_deg);
  k("loop_seed_skip_inlier_ratio", o.loop_seed_skip_inlier_ratio);
  k("loop_loss", o.optimizer.loop_loss);
  k("loop_loss_scale", o.optimizer.loop_loss_scale);
  k("outlier_chi2", o.optimizer.outlier_chi2);
  k("max_outlier_rounds", o.optimizer.max_outlier_rounds);
  k("optimizer_max_iterations", o.optimizer.max_iterations);
  k("optimise_on_loop", o.optimise_on_loop);
  k("cloud_voxel", o.cloud.voxel_size);
  k("cloud_stride", o.cloud.stride);
  k("cloud_min_depth", o.cloud.min_depth);
  k("cloud_max_depth", o.cloud.max_depth);
  const auto [model_to, model_from] = enumKey<SubmapModelKind>(&toString, &parseSubmapModelKind);
  k.convert("submap_model", o.submap_model, model_to, model_from);
  // Loop verification by view consistency, the optimisation gate and the fused map (issue 17, docs/backend.md).
  k("loop_check_views", o.loop_check_views);
  k("loop_min_overlap", o.loop_min_overlap);
  k("loop_min_consistent", o.loop_min_consistent);
  k("loop_max_free_space", o.loop_max_free_space);
  k("loop_min_ncc", o.loop_min_ncc);
  k("loop_covariance_scale", o.loop_covariance_scale);
  k("loop_min_innovation_chi2", o.loop_min_innovation_chi2);
  k("consistency_gate", o.gate.enabled);
  k("gate_sequential_chi2_max", o.gate.sequential_chi2_max);
  k("gate_witnesses", o.gate.witnesses);
  k("fuse_submaps", o.fuse_submaps);
  k("track_submap", o.track_submap);
  k("fuse_with_tracker", o.fuse_with_tracker);
  k("submap_seed_frames", o.submap_seed_frames);
  k("submap_seed_previous", o.submap_seed_previous);
}

void bind(Keys& k, RunOptions& o) {
  k("dataset", o.dataset);
  k("out", o.out);
  k("camera", o.camera);
  k("max_frames", o.max_frames);
  k("skip_bad_frames", o.skip_bad_frames);
  k("quiet", o.quiet);
  k("undistort", o.undistort);
  k("rpe_delta", o.rpe_delta);
  k("realtime", o.realtime);
  k("realtime_slack", o.realtime_slack);
  k("prefault_mb", o.prefault_mb);
  k("prefault_voxel_mb", o.prefault_voxel_mb);
  k("rgb_topic", o.rgb_topic);
  k("depth_topic", o.depth_topic);
  k("groundtruth", o.groundtruth);
  k.section("synthetic", [&](Keys& s) {
    s("frames", o.synthetic_frames);
    s("noise", o.synthetic_noise);
    s("write", o.synthetic_write);
  });
  k.section("backend", [&](Keys& s) { bind(s, o.backend); });
  k.section("tracker", [&](Keys& s) { bind(s, o.tracker); });
}

template <class T>
json toJsonVia(const T& options) {
  json out = json::object();
  Keys k = Keys::writer(out);
  bind(k, const_cast<T&>(options));  // the writer only reads the fields
  return out;
}

// ---- range checks of the structs whose modules have no validate() of their own, and the run itself

void check(bool ok, const std::string& message) {
  if (!ok) throw Error(message);
}

bool finitePositive(double v) { return std::isfinite(v) && v > 0; }
bool finiteNonNegative(double v) { return std::isfinite(v) && v >= 0; }

void validatePyramid(const PyramidOptions& p, const std::string& at) {
  check(p.levels >= 1 && p.levels <= 6, fmt::format("{}.levels must be in 1..6 (got {})", at, p.levels));
  check(finitePositive(p.max_depth_jump), fmt::format("{}.max_depth_jump must be > 0 (got {})", at, p.max_depth_jump));
  check(finiteNonNegative(p.min_depth) && std::isfinite(p.max_depth) && p.min_depth < p.max_depth,
        fmt::format("{}: need 0 <= min_depth < max_depth (got {}, {})", at, p.min_depth, p.max_depth));
  check(p.bilateral.radius >= 0 && p.bilateral.radius <= 10,
        fmt::format("{}.bilateral.radius must be in 0..10 (got {})", at, p.bilateral.radius));
  check(finitePositive(p.bilateral.sigma_space) && finitePositive(p.bilateral.sigma_depth),
        fmt::format("{}.bilateral.sigma_space and sigma_depth must be > 0 (got {}, {})", at, p.bilateral.sigma_space,
                    p.bilateral.sigma_depth));
}

void validateCounts(const std::vector<int>& counts, int levels, bool allow_empty, int min_value, const char* key,
                    const char* what) {
  if (counts.empty() && allow_empty) return;
  check(int(counts.size()) >= levels,
        fmt::format("{} needs one {} per pyramid level{} ({} given, {} levels)", key, what,
                    allow_empty ? " or none" : "", counts.size(), levels));
  for (int c : counts)
    check(c >= min_value && c <= 1000, fmt::format("{}: each {} must be in {}..1000 (got {})", key, what, min_value, c));
}

void validateTracker(const TrackerConfig& t) {
  validatePyramid(t.pyramid, "tracker.pyramid");
  const auto& i = t.icp;
  validateCounts(i.iterations, t.pyramid.levels, false, 0, "tracker.icp.iterations", "iteration count");
  check(finitePositive(i.max_distance), fmt::format("tracker.icp.max_distance must be > 0 (got {})", i.max_distance));
  check(i.max_normal_angle_deg > 0 && i.max_normal_angle_deg <= 180,
        fmt::format("tracker.icp.max_normal_angle_deg must be in (0, 180] (got {})", i.max_normal_angle_deg));
  check(finiteNonNegative(i.stop_translation) && finiteNonNegative(i.stop_rotation_deg),
        "tracker.icp.stop_translation and stop_rotation_deg must be >= 0");
  check(i.min_inliers >= 6, fmt::format("tracker.icp.min_inliers must be >= 6 (got {})", i.min_inliers));
  check(finiteNonNegative(i.min_eigenvalue), fmt::format("tracker.icp.min_eigenvalue must be >= 0 (got {})", i.min_eigenvalue));
  check(finiteNonNegative(i.huber_delta), fmt::format("tracker.icp.huber_delta must be >= 0 (got {})", i.huber_delta));
  check(finiteNonNegative(i.depth_weight_power) && i.depth_weight_power <= 10,
        fmt::format("tracker.icp.depth_weight_power must be in [0, 10] (got {})", i.depth_weight_power));
  check(i.finest_level_stride >= 1 && i.finest_level_stride <= 64,
        fmt::format("tracker.icp.finest_level_stride must be in 1..64 (got {})", i.finest_level_stride));
  validateCounts(i.level_strides, t.pyramid.levels, true, 1, "tracker.icp.level_strides", "stride");
  check(finitePositive(i.photometric_huber),
        fmt::format("tracker.icp.photometric_huber must be > 0 (got {})", i.photometric_huber));
  check(i.photometric_levels >= 0, fmt::format("tracker.icp.photometric_levels must be >= 0 (got {})", i.photometric_levels));
  check(t.min_inlier_ratio >= 0 && t.min_inlier_ratio <= 1,
        fmt::format("tracker.min_inlier_ratio must be in [0, 1] (got {})", t.min_inlier_ratio));
  check(t.keyframe_translation >= 0 && t.keyframe_rotation_deg >= 0 && t.keyframe_min_inlier_ratio >= 0 &&
            t.keyframe_min_inlier_ratio <= 1,
        fmt::format("tracker.keyframe_translation, keyframe_rotation_deg must be >= 0 and keyframe_min_inlier_ratio "
                    "in [0, 1] (got {}, {}, {})",
                    t.keyframe_translation, t.keyframe_rotation_deg, t.keyframe_min_inlier_ratio));
  {
    auto r = t.registration;  // the tracker name fills in metric, solver and search; check the rest
    r.search = "kdtree";
    r.metric = RegistrationMetric::PointToPlane;
    r.solver = RegistrationSolver::GaussNewton;
    check(r.search_options.overlap >= 0.0f && std::isfinite(r.search_options.overlap),
          fmt::format("tracker.registration.search_overlap must be >= 0 (got {})", r.search_options.overlap));
    check(r.search_options.representatives >= 0,
          fmt::format("tracker.registration.search_representatives must be >= 0 (got {})",
                      r.search_options.representatives));
    try {
      validate(r);
    } catch (const Error& e) {
      fail("tracker.{}", e.what());
    }
  }
  const auto& m = t.mapping;
  const auto& v = m.volume;
  // Bounds on the map's work and memory: blocks per ray grow as truncation / voxel, blocks per surface area as
  // 1 / voxel^2. Below 2 mm a VGA frame alone allocates ~1 GB of blocks (docs/configuration.md).
  check(v.voxel_size >= 0.002f && v.voxel_size <= 1.0f,
        fmt::format("tracker.mapping.voxel_size must be in [0.002, 1] m (got {}): smaller voxels need more memory "
                    "than a machine has (about 1 GB per frame below 2 mm)",
                    v.voxel_size));
  check(v.truncation >= v.voxel_size && v.truncation <= 32 * v.voxel_size,
        fmt::format("tracker.mapping.truncation must be 1 to 32 voxels (got {} m for {} m voxels)", v.truncation,
                    v.voxel_size));
  check(v.max_weight >= 1 && v.max_weight <= 255,
        fmt::format("tracker.mapping.max_weight must be in 1..255 (got {})", v.max_weight));
  check(finiteNonNegative(v.min_depth) && std::isfinite(v.max_depth) && v.min_depth < v.max_depth,
        fmt::format("tracker.mapping: need 0 <= min_depth < max_depth (got {}, {})", v.min_depth, v.max_depth));
  check(v.allocation_stride >= 1 && v.allocation_stride <= 64,
        fmt::format("tracker.mapping.allocation_stride must be in 1..64 (got {})", v.allocation_stride));
  check(v.inactive_frames >= 0, fmt::format("tracker.mapping.inactive_frames must be >= 0 (got {})", v.inactive_frames));
  check(finiteNonNegative(v.memory_budget_mb),
        fmt::format("tracker.mapping.memory_budget_mb must be >= 0 (got {})", v.memory_budget_mb));
  check(m.raycast_scale >= 0.05 && m.raycast_scale <= 2.0,
        fmt::format("tracker.mapping.raycast_scale must be in [0.05, 2] (got {})", m.raycast_scale));
  check(finitePositive(m.raycast_max_depth) && m.raycast_max_depth <= 100,
        fmt::format("tracker.mapping.raycast_max_depth must be in (0, 100] m (got {})", m.raycast_max_depth));
  check(finiteNonNegative(m.recast_rotation_deg) && finiteNonNegative(m.recast_translation),
        fmt::format("tracker.mapping.recast_rotation_deg and recast_translation must be >= 0 (got {}, {})",
                    m.recast_rotation_deg, m.recast_translation));
  check(finiteNonNegative(m.icp_max_distance),
        fmt::format("tracker.mapping.icp_max_distance must be >= 0 (got {})", m.icp_max_distance));
  validateCounts(m.icp_iterations, t.pyramid.levels, true, 0, "tracker.mapping.icp_iterations", "count");
  validateCounts(m.icp_strides, t.pyramid.levels, true, 1, "tracker.mapping.icp_strides", "stride");
  check(finiteNonNegative(m.photometric_weight),
        fmt::format("tracker.mapping.photometric_weight must be >= 0 (got {})", m.photometric_weight));
  check(m.render_views >= 0 && m.render_views <= 100,
        fmt::format("tracker.mapping.render_views must be in 0..100 (got {})", m.render_views));
  validate(t.landmarks);
  validate(t.grid);
  const auto& g = t.grid;
  std::int64_t hypotheses = 1;
  for (int a = 0; a < 3; ++a) hypotheses *= std::int64_t(g.translation_steps[a]) * g.rotation_steps[a];
  check(hypotheses <= 10'000'000,
        fmt::format("tracker.grid: {} hypotheses per round (product of the six step counts) is more than 10^7",
                    hypotheses));
  check(finitePositive(g.inlier_distance),
        fmt::format("tracker.grid.inlier_distance must be > 0 (got {})", g.inlier_distance));
  const auto& c = g.contours;
  check(finitePositive(c.relative_gradient_threshold) && finitePositive(c.max_link_jump),
        "tracker.grid.contours.relative_gradient_threshold and max_link_jump must be > 0");
  check(c.min_length_pixels >= 1 && c.sample_spacing >= 1 && c.max_samples >= 0,
        "tracker.grid.contours: min_length_pixels and sample_spacing must be >= 1, max_samples >= 0");
  check(g.distance_map.tile_rows >= 1 && g.distance_map.tile_columns >= 1,
        "tracker.grid.distance_map.tile_rows and tile_columns must be >= 1");
  validate(t.robust.features);
  validate(t.robust.health);
  validate(t.robust.kalman);
  const auto& rc = t.robust.recovery;
  check(rc.widening >= 1 && rc.widening <= 10,
        fmt::format("tracker.robust.recovery.widening must be in [1, 10] (got {})", rc.widening));
  check(rc.widened_ratio > 0 && rc.widened_ratio <= 1,
        fmt::format("tracker.robust.recovery.widened_ratio must be in (0, 1] (got {})", rc.widened_ratio));
  check(finitePositive(rc.max_refinement_translation) && finitePositive(rc.max_refinement_rotation_deg),
        "tracker.robust.recovery.max_refinement_translation and _rotation_deg must be > 0");
  check(rc.grid_refinement_steps == 0 ||
            (rc.grid_refinement_steps >= 3 && rc.grid_refinement_steps <= 15 && rc.grid_refinement_steps % 2 == 1),
        fmt::format("tracker.robust.recovery.grid_refinement_steps must be 0 (tracker.grid's) or odd in 3..15 (got {})",
                    rc.grid_refinement_steps));
  check(rc.max_failures_before_rekey >= 1,
        fmt::format("tracker.robust.recovery.max_failures_before_rekey must be >= 1 (got {})",
                    rc.max_failures_before_rekey));
  const auto& k = t.mask;
  check(!k.reference_gaps.empty(), "tracker.mask.reference_gaps must name at least one gap");
  for (int gap : k.reference_gaps)
    check(gap >= 1 && gap <= 1000, fmt::format("tracker.mask.reference_gaps: each gap must be in 1..1000 (got {})", gap));
  for (const auto& [name, value] :
       {std::pair{"residual_sigmas", k.residual_sigmas}, {"min_residual", k.min_residual},
        {"window_per_frame", k.window_per_frame}, {"min_seed_fraction", k.min_seed_fraction},
        {"grow_step", k.grow_step}, {"grow_band", k.grow_band}, {"grow_margin", k.grow_margin},
        {"hog_depth_band", k.hog_depth_band}, {"target_accel_sigma", k.target_accel_sigma},
        {"target_meas_sigma", k.target_meas_sigma}, {"target_gate", k.target_gate}})
    check(finiteNonNegative(value), fmt::format("tracker.mask.{} must be finite and >= 0 (got {})", name, value));
  for (const auto& [name, value] :
       {std::pair{"reference_window", k.reference_window}, {"min_seed_area", k.min_seed_area},
        {"min_area", k.min_area}, {"dilate_px", k.dilate_px}, {"predict_dilate_px", k.predict_dilate_px},
        {"target_max_missed", k.target_max_missed}})
    check(value >= 0 && value <= 10000, fmt::format("tracker.mask.{} must be in 0..10000 (got {})", name, value));
}

// ---- YAML

std::string shown(const std::string& s) {
  std::string out;
  for (unsigned char ch : s) {
    if (ch >= 0x20 && ch < 0x7f) out += char(ch);
    else out += fmt::format("\\x{:02x}", ch);
  }
  return out;
}

/// Whether `s` is well-formed UTF-8 without control characters (paths, names, topics: text a person typed).
bool isPlainText(const std::string& s) {
  for (std::size_t i = 0; i < s.size();) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c < 0x20 || c == 0x7f) return false;
    const int extra = c < 0x80 ? 0 : (c >> 5) == 0x6 ? 1 : (c >> 4) == 0xe ? 2 : (c >> 3) == 0x1e ? 3 : -1;
    if (extra < 0 || i + std::size_t(extra) >= s.size() + (extra == 0)) return false;  // bad lead byte, cut short
    for (int k = 1; k <= extra; ++k)
      if ((static_cast<unsigned char>(s[i + k]) & 0xc0) != 0x80) return false;
    if ((extra == 1 && c < 0xc2) || (extra == 2 && c == 0xe0 && static_cast<unsigned char>(s[i + 1]) < 0xa0) ||
        (extra == 3 && (c > 0xf4 || (c == 0xf0 && static_cast<unsigned char>(s[i + 1]) < 0x90))))
      return false;  // overlong forms and code points beyond U+10FFFF
    i += std::size_t(extra) + 1;
  }
  return true;
}

/// YAML scalar/sequence/map -> JSON, with scalars typed like the default they replace. Duplicate keys and
/// non-finite numbers are errors (yaml-cpp would keep the last and read .inf / .nan as numbers).
json yamlToJson(const YAML::Node& node, const json& like, const std::string& key_path, const std::string& source) {
  try {
    if (node.IsMap()) {
      if (!like.is_object()) fail("{}: '{}' must be a value, not a map", source, key_path);
      json out = like;
      std::set<std::string> seen;
      for (const auto& kv : node) {
        if (!kv.first.IsScalar()) fail("{}: a key under '{}' is not a plain name", source, key_path);
        const std::string key = kv.first.as<std::string>();
        const std::string path = key_path.empty() ? key : key_path + "." + key;
        if (!like.contains(key)) fail("{}: unknown configuration key '{}'", source, shown(path));
        if (!seen.insert(key).second) fail("{}: key '{}' is given twice", source, path);
        out[key] = yamlToJson(kv.second, like.at(key), path, source);
      }
      return out;
    }
    if (node.IsSequence()) {
      if (!like.is_array()) fail("{}: '{}' must not be a list", source, key_path);
      // Items are typed like the default list's first item; an empty default list holds integers.
      const json item_like = like.empty() ? json(0) : like.front();
      json out = json::array();
      for (const auto& item : node) {
        if (out.size() >= 1000) fail("{}: '{}' has more than 1000 items", source, key_path);
        out.push_back(yamlToJson(item, item_like, key_path + "[]", source));
      }
      if (like.size() == 3 && key_path.rfind("tracker.grid.", 0) == 0 && out.size() != 3)
        fail("{}: {} needs 3 values (x, y, z), got {}", source, key_path, out.size());
      return out;
    }
    if (node.IsNull()) return like;
    if (!like.is_primitive()) fail("{}: '{}' must be a map or list, not '{}'", source, key_path, shown(node.Scalar()));
    if (like.is_boolean()) return node.as<bool>();
    if (like.is_number_unsigned()) {
      const long long v = node.as<long long>();
      if (v < 0) fail("{}: '{}' must be >= 0 (got {})", source, key_path, v);
      return static_cast<std::uint64_t>(v);
    }
    if (like.is_number_integer()) return node.as<int>();
    if (like.is_number()) {
      const double v = node.as<double>();
      if (!std::isfinite(v)) fail("{}: '{}' must be a finite number (got '{}')", source, key_path, shown(node.Scalar()));
      return v;
    }
    if (like.is_string()) {
      // The configuration is printed back (run.json, configToYaml): bytes that are not text would not survive.
      const std::string text = node.as<std::string>();
      if (!isPlainText(text))
        fail("{}: '{}' must be UTF-8 text without control characters (got '{}')", source, key_path, shown(text));
      return text;
    }
    fail("{}: '{}' has an unexpected value", source, key_path);
  } catch (const YAML::Exception& e) {
    fail("{}: bad value for '{}': {}", source, key_path,
         node.IsScalar() ? fmt::format("'{}' is not a {}", shown(node.Scalar()),
                                       like.is_boolean() ? "boolean (true/false)"
                                       : like.is_number_integer() ? "whole number in range"
                                       : like.is_number() ? "number" : "string")
                         : e.what());
  }
}

void emitYaml(YAML::Emitter& out, const json& j) {
  if (j.is_object()) {
    out << YAML::BeginMap;
    for (const auto& [k, v] : j.items()) {
      out << YAML::Key << k << YAML::Value;
      emitYaml(out, v);
    }
    out << YAML::EndMap;
  } else if (j.is_array()) {
    out << YAML::Flow << YAML::BeginSeq;
    for (const auto& v : j) emitYaml(out, v);
    out << YAML::EndSeq;
  } else if (j.is_boolean()) {
    out << j.get<bool>();
  } else if (j.is_number_unsigned()) {
    out << j.get<unsigned long long>();
  } else if (j.is_number_integer()) {
    out << j.get<long long>();
  } else if (j.is_number()) {
    // Shortest spelling that reads back to the same double (yaml-cpp would print 17 digits: 0.20000000000000001).
    const double d = j.get<double>();
    out << (std::isfinite(d) ? fmt::format("{}", d) : d < 0 ? "-.inf" : d > 0 ? ".inf" : ".nan");
  } else {
    out << YAML::DoubleQuoted << j.get<std::string>();
  }
}

/// Float options widened to double print as 0.0099999997764825821; a value that is exactly a float is shown
/// by its shortest float spelling instead (0.01), which reads back to the same float.
json withShortFloats(json j) {
  if (j.is_object() || j.is_array()) {
    for (auto& v : j) v = withShortFloats(v);
  } else if (j.is_number_float()) {
    const double d = j.get<double>();
    const float f = static_cast<float>(d);
    if (std::isfinite(d) && static_cast<double>(f) == d) return std::stod(fmt::format("{}", f));
  }
  return j;
}

void flattenKeys(const json& j, const std::string& prefix, std::vector<std::string>& out) {
  for (const auto& [k, v] : j.items()) {
    const std::string path = prefix.empty() ? k : prefix + "." + k;
    if (v.is_object()) flattenKeys(v, path, out);
    else out.push_back(path);
  }
}

}  // namespace

void validate(const RunOptions& o) {
  check(o.max_frames >= 0, fmt::format("max_frames must be >= 0 (got {}; 0 = all)", o.max_frames));
  check(o.synthetic_frames >= 1 && o.synthetic_frames <= kMaxSyntheticFrames,
        fmt::format("synthetic.frames must be in 1..{} (got {})", kMaxSyntheticFrames, o.synthetic_frames));
  check(o.synthetic_noise == "none" || o.synthetic_noise == "kinect",
        fmt::format("synthetic.noise must be none or kinect (got '{}')", shown(o.synthetic_noise)));
  check(std::isfinite(o.rpe_delta) && o.rpe_delta > 0,
        fmt::format("rpe_delta must be a positive number of seconds (got {})", o.rpe_delta));
  check(!o.out.empty(), "out must name an output folder (got an empty string)");
  check(std::isfinite(o.realtime_slack) && o.realtime_slack >= 0,
        fmt::format("realtime_slack must be finite and >= 0 (got {})", o.realtime_slack));
  check(o.prefault_mb >= -1 && o.prefault_mb <= 4096,
        fmt::format("prefault_mb must be -1 (sized from the camera), 0 (off) or up to 4096 MB (got {})", o.prefault_mb));
  check(o.prefault_voxel_mb >= -1 && o.prefault_voxel_mb <= 4096,
        fmt::format("prefault_voxel_mb must be -1 (sized from the memory budget), 0 (off) or up to 4096 MB (got {})",
                    o.prefault_voxel_mb));
  validateTracker(o.tracker);
  validate(o.backend);
}

nlohmann::json backendConfigToJson(const BackendOptions& options) { return toJsonVia(options); }

void backendConfigFromJson(const nlohmann::json& j, BackendOptions& options) {
  Keys k = Keys::reader(j, "backend");
  bind(k, options);
  validate(options);
}

nlohmann::json configToJson(const RunOptions& options) { return withShortFloats(toJsonVia(options)); }

void configFromJson(const nlohmann::json& j, RunOptions& options) {
  Keys k = Keys::reader(j);
  bind(k, options);
  validate(options);
}

std::vector<std::string> configKeys() {
  std::vector<std::string> keys;
  const RunOptions defaults;
  flattenKeys(toJsonVia(defaults), "", keys);
  return keys;
}

std::string configToYaml(const RunOptions& options) {
  YAML::Emitter out;
  emitYaml(out, withShortFloats(toJsonVia(options)));
  return std::string(out.c_str()) + "\n";
}

void applyYamlConfig(const std::string& yaml_text, const std::string& source_name, RunOptions& options) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    fail("{}: not valid YAML: {}", source_name, e.what());
  }
  if (root.IsNull()) return;  // an empty file changes nothing
  if (!root.IsMap()) fail("{}: the configuration must be a YAML map", source_name);
  const json merged = yamlToJson(root, toJsonVia(options), "", source_name);
  try {
    configFromJson(merged, options);
  } catch (const Error& e) {
    fail("{}: {}", source_name, e.what());
  }
}

}  // namespace rgbdslam
