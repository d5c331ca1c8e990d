// Configuration <-> JSON/YAML. One table of keys (toJson/fromJson below) serves run.json, --print-config
// and the YAML reader, so documentation, defaults and parsing cannot drift apart.
#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <limits>

#include "rgbdslam/core/error.h"
#include "rgbdslam/odometry/tracking_health.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "rgbdslam/pipeline/slam_backend_runner.h"

namespace rgbdslam {
namespace {

using nlohmann::json;

/// tracker.grid.* (the hypothesis-grid trackers grid / grid+icp, seed 001).
json gridToJson(const GridOptions& g) {
  return json{{"translation_range", g.translation_range},
              {"rotation_range_deg", g.rotation_range_deg},
              {"translation_steps", g.translation_steps},
              {"rotation_steps", g.rotation_steps},
              {"refinements", g.refinements},
              {"alpha", g.alpha},
              {"max_distance", g.max_distance},
              {"bresenham", g.bresenham},
              {"simd", g.simd},
              {"level", g.level},
              {"inlier_distance", g.inlier_distance},
              {"contours",
               {{"relative_gradient_threshold", g.contours.relative_gradient_threshold},
                {"min_length_pixels", g.contours.min_length_pixels},
                {"max_link_jump", g.contours.max_link_jump},
                {"sample_spacing", g.contours.sample_spacing},
                {"max_samples", g.contours.max_samples}}}};
}

void gridFromJson(const json& j, GridOptions& g) {
  for (const char* key : {"translation_range", "rotation_range_deg", "translation_steps", "rotation_steps"})
    if (!j.at(key).is_array() || j.at(key).size() != 3) fail("tracker.grid.{} needs 3 values (x, y, z)", key);
  j.at("translation_range").get_to(g.translation_range);
  j.at("rotation_range_deg").get_to(g.rotation_range_deg);
  j.at("translation_steps").get_to(g.translation_steps);
  j.at("rotation_steps").get_to(g.rotation_steps);
  j.at("refinements").get_to(g.refinements);
  j.at("alpha").get_to(g.alpha);
  j.at("max_distance").get_to(g.max_distance);
  j.at("bresenham").get_to(g.bresenham);
  j.at("simd").get_to(g.simd);
  j.at("level").get_to(g.level);
  j.at("inlier_distance").get_to(g.inlier_distance);
  const json& c = j.at("contours");
  c.at("relative_gradient_threshold").get_to(g.contours.relative_gradient_threshold);
  c.at("min_length_pixels").get_to(g.contours.min_length_pixels);
  c.at("max_link_jump").get_to(g.contours.max_link_jump);
  c.at("sample_spacing").get_to(g.contours.sample_spacing);
  c.at("max_samples").get_to(g.contours.max_samples);
  validate(g);
}

/// tracker.robust: features, health check, recovery and Kalman prior (odometry/robust_options.h).
json robustToJson(const RobustTrackingOptions& r) {
  const auto& f = r.features;
  const auto& h = r.health;
  const auto& c = r.recovery;
  const auto& k = r.kalman;
  return json{{"features",
               {{"detector", f.detector},
                {"max_features", f.max_features},
                {"ratio", f.ratio},
                {"cross_check", f.cross_check},
                {"ransac_iterations", f.ransac_iterations},
                {"inlier_threshold", f.inlier_threshold},
                {"min_inliers", f.min_inliers},
                {"min_depth", f.min_depth},
                {"max_depth", f.max_depth}}},
              {"health",
               {{"min_inlier_ratio", h.min_inlier_ratio},
                {"max_rmse", h.max_rmse},
                {"max_translation_std", h.max_translation_std},
                {"max_rotation_std_deg", h.max_rotation_std_deg},
                {"max_velocity_change", h.max_velocity_change},
                {"max_angular_velocity_change_deg", h.max_angular_velocity_change_deg}}},
              {"recovery",
               {{"enabled", c.enabled},
                {"widening", c.widening},
                {"widened_ratio", c.widened_ratio},
                {"max_refinement_translation", c.max_refinement_translation},
                {"max_refinement_rotation_deg", c.max_refinement_rotation_deg},
                {"max_failures_before_rekey", c.max_failures_before_rekey},
                {"doubt_inlier_fraction", c.doubt_inlier_fraction},
                {"doubt_window", c.doubt_window},
                {"doubt_rotation_deg", c.doubt_rotation_deg},
                {"doubt_translation", c.doubt_translation}}},
              {"kalman",
               {{"measurement_sigma_translation", k.measurement_sigma_translation},
                {"measurement_sigma_rotation_deg", k.measurement_sigma_rotation_deg},
                {"acceleration_sigma", k.acceleration_sigma},
                {"angular_acceleration_sigma_deg", k.angular_acceleration_sigma_deg}}}};
}

void robustFromJson(const json& j, RobustTrackingOptions& r) {
  const json& f = j.at("features");
  f.at("detector").get_to(r.features.detector);
  f.at("max_features").get_to(r.features.max_features);
  f.at("ratio").get_to(r.features.ratio);
  f.at("cross_check").get_to(r.features.cross_check);
  f.at("ransac_iterations").get_to(r.features.ransac_iterations);
  f.at("inlier_threshold").get_to(r.features.inlier_threshold);
  f.at("min_inliers").get_to(r.features.min_inliers);
  f.at("min_depth").get_to(r.features.min_depth);
  f.at("max_depth").get_to(r.features.max_depth);
  const json& h = j.at("health");
  h.at("min_inlier_ratio").get_to(r.health.min_inlier_ratio);
  h.at("max_rmse").get_to(r.health.max_rmse);
  h.at("max_translation_std").get_to(r.health.max_translation_std);
  h.at("max_rotation_std_deg").get_to(r.health.max_rotation_std_deg);
  h.at("max_velocity_change").get_to(r.health.max_velocity_change);
  h.at("max_angular_velocity_change_deg").get_to(r.health.max_angular_velocity_change_deg);
  const json& c = j.at("recovery");
  c.at("enabled").get_to(r.recovery.enabled);
  c.at("widening").get_to(r.recovery.widening);
  c.at("widened_ratio").get_to(r.recovery.widened_ratio);
  c.at("max_refinement_translation").get_to(r.recovery.max_refinement_translation);
  c.at("max_refinement_rotation_deg").get_to(r.recovery.max_refinement_rotation_deg);
  c.at("max_failures_before_rekey").get_to(r.recovery.max_failures_before_rekey);
  c.at("doubt_inlier_fraction").get_to(r.recovery.doubt_inlier_fraction);
  c.at("doubt_window").get_to(r.recovery.doubt_window);
  c.at("doubt_rotation_deg").get_to(r.recovery.doubt_rotation_deg);
  c.at("doubt_translation").get_to(r.recovery.doubt_translation);
  const json& k = j.at("kalman");
  k.at("measurement_sigma_translation").get_to(r.kalman.measurement_sigma_translation);
  k.at("measurement_sigma_rotation_deg").get_to(r.kalman.measurement_sigma_rotation_deg);
  k.at("acceleration_sigma").get_to(r.kalman.acceleration_sigma);
  k.at("angular_acceleration_sigma_deg").get_to(r.kalman.angular_acceleration_sigma_deg);
  validate(r.features);
  validate(r.health);
  validate(r.kalman);
}

json toJson(const RunOptions& o) {
  const auto& t = o.tracker;
  const auto& p = t.pyramid;
  const auto& i = t.icp;
  return json{
      {"dataset", o.dataset},
      {"out", o.out},
      {"camera", o.camera},
      {"max_frames", o.max_frames},
      {"skip_bad_frames", o.skip_bad_frames},
      {"quiet", o.quiet},
      {"undistort", o.undistort},
      {"rpe_delta", o.rpe_delta},
      {"realtime", o.realtime},
      {"realtime_slack", o.realtime_slack},
      {"synthetic", {{"frames", o.synthetic_frames}, {"noise", o.synthetic_noise}, {"write", o.synthetic_write}}},
      {"backend", backendConfigToJson(o.backend)},
      {"tracker",
       {{"name", t.name},
        {"motion_model", toString(t.motion_model)},
        {"min_inlier_ratio", t.min_inlier_ratio},
        {"pyramid",
         {{"levels", p.levels},
          {"max_depth_jump", p.max_depth_jump},
          {"min_depth", p.min_depth},
          {"max_depth", p.max_depth},
          {"bilateral",
           {{"radius", p.bilateral.radius},
            {"sigma_space", p.bilateral.sigma_space},
            {"sigma_depth", p.bilateral.sigma_depth}}}}},
        {"icp",
         {{"iterations", i.iterations},
          {"max_distance", i.max_distance},
          {"max_normal_angle_deg", i.max_normal_angle_deg},
          {"stop_translation", i.stop_translation},
          {"stop_rotation_deg", i.stop_rotation_deg},
          {"min_inliers", i.min_inliers},
          {"min_eigenvalue", i.min_eigenvalue},
          {"huber_delta", i.huber_delta},
          {"depth_weight_power", i.depth_weight_power},
          {"finest_level_stride", i.finest_level_stride}}},
        {"registration",
         {{"search_representatives", t.registration.search_options.representatives},
          {"search_overlap", t.registration.search_options.overlap},
          {"alpha", t.registration.alpha},
          {"delta", std::isfinite(t.registration.delta) ? double(t.registration.delta) : 0.0},
          {"max_distance", t.registration.max_distance},
          {"max_normal_angle_deg", t.registration.max_normal_angle * 180.0 / M_PI},
          {"max_iterations", t.registration.max_iterations},
          {"kernel", toString(t.registration.kernel)},
          {"kernel_scale", t.registration.kernel_scale}}},
        {"mapping",
         {{"voxel_size", t.mapping.volume.voxel_size},
          {"truncation", t.mapping.volume.truncation},
          {"max_weight", t.mapping.volume.max_weight},
          {"min_depth", t.mapping.volume.min_depth},
          {"max_depth", t.mapping.volume.max_depth},
          {"allocation_stride", t.mapping.volume.allocation_stride},
          {"integrate_colour", t.mapping.volume.integrate_colour},
          {"inactive_frames", t.mapping.volume.inactive_frames},
          {"memory_budget_mb", t.mapping.volume.memory_budget_mb},
          {"swap_dir", t.mapping.volume.swap_dir},
          {"raycast_scale", t.mapping.raycast_scale},
          {"raycast_max_depth", t.mapping.raycast_max_depth},
          {"icp_max_distance", t.mapping.icp_max_distance},
          {"icp_iterations", t.mapping.icp_iterations},
          {"icp_strides", t.mapping.icp_strides},
          {"raycast_depth_hint", t.mapping.raycast_depth_hint},
          {"photometric_weight", t.mapping.photometric_weight},
          {"render_views", t.mapping.render_views},
          {"write_mesh", t.mapping.write_mesh}}},
        {"landmarks",
         {{"count", t.landmarks.count},
          {"reference_count", t.landmarks.reference_count},
          {"border_fraction", t.landmarks.border_fraction},
          {"sampling", t.landmarks.sampling},
          {"seed", t.landmarks.seed},
          {"foreground_depth", t.landmarks.foreground_depth}}},
        {"grid", gridToJson(t.grid)},
        {"robust", robustToJson(t.robust)},
        {"mask_moving", t.mask_moving},
        {"mask",
         {{"reference_gaps", t.mask.reference_gaps},
          {"residual_sigmas", t.mask.residual_sigmas},
          {"min_residual", t.mask.min_residual},
          {"reference_window", t.mask.reference_window},
          {"window_per_frame", t.mask.window_per_frame},
          {"min_seed_area", t.mask.min_seed_area},
          {"min_seed_fraction", t.mask.min_seed_fraction},
          {"grow_step", t.mask.grow_step},
          {"grow_band", t.mask.grow_band},
          {"grow_margin", t.mask.grow_margin},
          {"min_area", t.mask.min_area},
          {"dilate_px", t.mask.dilate_px},
          {"predict_dilate_px", t.mask.predict_dilate_px},
          {"hog", t.mask.hog},
          {"hog_depth_band", t.mask.hog_depth_band},
          {"target_accel_sigma", t.mask.target_accel_sigma},
          {"target_meas_sigma", t.mask.target_meas_sigma},
          {"target_gate", t.mask.target_gate},
          {"target_max_missed", t.mask.target_max_missed}}}}}};
}

void fromJson(const json& j, RunOptions& o) {
  j.at("dataset").get_to(o.dataset);
  j.at("out").get_to(o.out);
  j.at("camera").get_to(o.camera);
  j.at("max_frames").get_to(o.max_frames);
  j.at("skip_bad_frames").get_to(o.skip_bad_frames);
  j.at("quiet").get_to(o.quiet);
  j.at("undistort").get_to(o.undistort);
  j.at("rpe_delta").get_to(o.rpe_delta);
  j.at("realtime").get_to(o.realtime);
  j.at("realtime_slack").get_to(o.realtime_slack);
  if (!(o.realtime_slack >= 0.0) || !std::isfinite(o.realtime_slack))
    fail("realtime_slack must be finite and >= 0 (got {})", o.realtime_slack);
  j.at("synthetic").at("frames").get_to(o.synthetic_frames);
  j.at("synthetic").at("noise").get_to(o.synthetic_noise);
  j.at("synthetic").at("write").get_to(o.synthetic_write);
  backendConfigFromJson(j.at("backend"), o.backend);
  const json& t = j.at("tracker");
  t.at("name").get_to(o.tracker.name);
  o.tracker.motion_model = parseMotionModel(t.at("motion_model").get<std::string>());
  t.at("min_inlier_ratio").get_to(o.tracker.min_inlier_ratio);
  const json& p = t.at("pyramid");
  auto& po = o.tracker.pyramid;
  p.at("levels").get_to(po.levels);
  p.at("max_depth_jump").get_to(po.max_depth_jump);
  p.at("min_depth").get_to(po.min_depth);
  p.at("max_depth").get_to(po.max_depth);
  p.at("bilateral").at("radius").get_to(po.bilateral.radius);
  p.at("bilateral").at("sigma_space").get_to(po.bilateral.sigma_space);
  p.at("bilateral").at("sigma_depth").get_to(po.bilateral.sigma_depth);
  const json& i = t.at("icp");
  auto& io = o.tracker.icp;
  i.at("iterations").get_to(io.iterations);
  i.at("max_distance").get_to(io.max_distance);
  i.at("max_normal_angle_deg").get_to(io.max_normal_angle_deg);
  i.at("stop_translation").get_to(io.stop_translation);
  i.at("stop_rotation_deg").get_to(io.stop_rotation_deg);
  i.at("min_inliers").get_to(io.min_inliers);
  i.at("min_eigenvalue").get_to(io.min_eigenvalue);
  i.at("huber_delta").get_to(io.huber_delta);
  i.at("depth_weight_power").get_to(io.depth_weight_power);
  i.at("finest_level_stride").get_to(io.finest_level_stride);
  const json& r = t.at("registration");
  auto& ro = o.tracker.registration;
  r.at("search_representatives").get_to(ro.search_options.representatives);
  r.at("search_overlap").get_to(ro.search_options.overlap);
  if (!(ro.search_options.overlap >= 0.0f))
    fail("tracker.registration.search_overlap must be >= 0 (got {})", ro.search_options.overlap);
  r.at("alpha").get_to(ro.alpha);
  const double delta = r.at("delta").get<double>();
  ro.delta = delta > 0.0 ? float(delta) : std::numeric_limits<float>::infinity();
  r.at("max_distance").get_to(ro.max_distance);
  ro.max_normal_angle = float(r.at("max_normal_angle_deg").get<double>() * M_PI / 180.0);
  r.at("max_iterations").get_to(ro.max_iterations);
  ro.kernel = parseRobustKernel(r.at("kernel").get<std::string>());
  r.at("kernel_scale").get_to(ro.kernel_scale);
  const json& m = t.at("mapping");
  auto& mo = o.tracker.mapping;
  m.at("voxel_size").get_to(mo.volume.voxel_size);
  m.at("truncation").get_to(mo.volume.truncation);
  m.at("max_weight").get_to(mo.volume.max_weight);
  m.at("min_depth").get_to(mo.volume.min_depth);
  m.at("max_depth").get_to(mo.volume.max_depth);
  m.at("allocation_stride").get_to(mo.volume.allocation_stride);
  m.at("integrate_colour").get_to(mo.volume.integrate_colour);
  m.at("inactive_frames").get_to(mo.volume.inactive_frames);
  m.at("memory_budget_mb").get_to(mo.volume.memory_budget_mb);
  m.at("swap_dir").get_to(mo.volume.swap_dir);
  m.at("raycast_scale").get_to(mo.raycast_scale);
  m.at("raycast_max_depth").get_to(mo.raycast_max_depth);
  m.at("icp_max_distance").get_to(mo.icp_max_distance);
  m.at("icp_iterations").get_to(mo.icp_iterations);
  m.at("icp_strides").get_to(mo.icp_strides);
  m.at("raycast_depth_hint").get_to(mo.raycast_depth_hint);
  m.at("photometric_weight").get_to(mo.photometric_weight);
  m.at("render_views").get_to(mo.render_views);
  m.at("write_mesh").get_to(mo.write_mesh);
  const json& l = t.at("landmarks");
  auto& lo = o.tracker.landmarks;
  l.at("count").get_to(lo.count);
  l.at("reference_count").get_to(lo.reference_count);
  l.at("border_fraction").get_to(lo.border_fraction);
  l.at("sampling").get_to(lo.sampling);
  l.at("seed").get_to(lo.seed);
  l.at("foreground_depth").get_to(lo.foreground_depth);
  gridFromJson(t.at("grid"), o.tracker.grid);
  robustFromJson(t.at("robust"), o.tracker.robust);
  t.at("mask_moving").get_to(o.tracker.mask_moving);
  const json& k = t.at("mask");
  auto& mk = o.tracker.mask;
  k.at("reference_gaps").get_to(mk.reference_gaps);
  k.at("residual_sigmas").get_to(mk.residual_sigmas);
  k.at("min_residual").get_to(mk.min_residual);
  k.at("reference_window").get_to(mk.reference_window);
  k.at("window_per_frame").get_to(mk.window_per_frame);
  k.at("min_seed_area").get_to(mk.min_seed_area);
  k.at("min_seed_fraction").get_to(mk.min_seed_fraction);
  k.at("grow_step").get_to(mk.grow_step);
  k.at("grow_band").get_to(mk.grow_band);
  k.at("grow_margin").get_to(mk.grow_margin);
  k.at("min_area").get_to(mk.min_area);
  k.at("dilate_px").get_to(mk.dilate_px);
  k.at("predict_dilate_px").get_to(mk.predict_dilate_px);
  k.at("hog").get_to(mk.hog);
  k.at("hog_depth_band").get_to(mk.hog_depth_band);
  k.at("target_accel_sigma").get_to(mk.target_accel_sigma);
  k.at("target_meas_sigma").get_to(mk.target_meas_sigma);
  k.at("target_gate").get_to(mk.target_gate);
  k.at("target_max_missed").get_to(mk.target_max_missed);
  if (po.levels < 1 || po.levels > 6) fail("tracker.pyramid.levels must be in 1..6 (got {})", po.levels);
  if (int(io.iterations.size()) < po.levels)
    fail("tracker.icp.iterations needs one count per pyramid level ({} given, {} levels)", io.iterations.size(),
         po.levels);
  if (!mo.icp_iterations.empty() && int(mo.icp_iterations.size()) < po.levels)
    fail("tracker.mapping.icp_iterations needs one count per pyramid level or none ({} given, {} levels)",
         mo.icp_iterations.size(), po.levels);
  if (o.max_frames < 0) fail("max_frames must be >= 0 (got {})", o.max_frames);
}

/// YAML scalar/sequence/map -> JSON, with scalars typed like the default they replace.
json yamlToJson(const YAML::Node& node, const json& like, const std::string& key_path, const std::string& source) {
  try {
    if (node.IsMap()) {
      if (!like.is_object()) fail("{}: '{}' must be a value, not a map", source, key_path);
      json out = like;
      for (const auto& kv : node) {
        const std::string key = kv.first.as<std::string>();
        const std::string path = key_path.empty() ? key : key_path + "." + key;
        if (!like.contains(key)) fail("{}: unknown configuration key '{}'", source, path);
        out[key] = yamlToJson(kv.second, like.at(key), path, source);
      }
      return out;
    }
    if (node.IsSequence()) {
      if (!like.is_array()) fail("{}: '{}' must not be a list", source, key_path);
      // Items are typed like the default list's first item (all lists so far hold integers).
      const json item_like = like.empty() ? json(0) : like.front();
      json out = json::array();
      for (const auto& item : node) out.push_back(yamlToJson(item, item_like, key_path + "[]", source));
      return out;
    }
    if (node.IsNull()) return like;
    if (like.is_boolean()) return node.as<bool>();
    if (like.is_number_integer()) return node.as<int>();
    if (like.is_number()) return node.as<double>();
    if (like.is_string()) return node.as<std::string>();
    fail("{}: '{}' must be a map or list", source, key_path);
  } catch (const YAML::Exception& e) {
    fail("{}: bad value for '{}': {}", source, key_path, e.what());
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

}  // namespace

nlohmann::json configToJson(const RunOptions& options) { return withShortFloats(toJson(options)); }

std::string configToYaml(const RunOptions& options) {
  YAML::Emitter out;
  emitYaml(out, withShortFloats(toJson(options)));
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
  const json merged = yamlToJson(root, toJson(options), "", source_name);
  try {
    fromJson(merged, options);
  } catch (const nlohmann::json::exception& e) {
    fail("{}: {}", source_name, e.what());
  }
}

}  // namespace rgbdslam
