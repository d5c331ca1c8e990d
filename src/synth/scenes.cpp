#include "scenes.h"

#include <cmath>

#include "random.h"
#include "rgbdslam/core/error.h"

namespace rgbdslam::synth::detail {
namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;
using Eigen::Vector3f;

constexpr double kPi = 3.14159265358979323846;

// Texture seeds: one independent stream per texture slot.
std::uint64_t textureSeed(std::uint64_t seed, std::uint64_t slot) { return hashOf(seed, 0x7E47u, slot); }

/// A furnished room, 4 m (x) by 5 m (y) by 2.6 m (z), floor at z = 0: walls, floor and ceiling with different
/// textures, a table with objects on it, a cabinet, shelves with books, a sideboard with a lamp, stacked
/// boxes, a bin, a stool and a framed picture -- depth structure in every viewing direction.
std::shared_ptr<Scene> buildRoom(std::uint64_t seed) {
  auto scene = std::make_shared<Scene>();
  scene->name = "room";
  Scene& s = *scene;
  const int planks = s.addMaterial(s.addTexture(plankTexture(textureSeed(seed, 1))));
  const int plaster = s.addMaterial(s.addTexture(plasterTexture(textureSeed(seed, 2), {0.85f, 0.8f, 0.7f}, 0.25f)));
  const int plaster_blue =
      s.addMaterial(s.addTexture(plasterTexture(textureSeed(seed, 3), {0.55f, 0.65f, 0.8f}, 0.3f)));
  const int wallpaper = s.addMaterial(s.addTexture(wallpaperTexture(textureSeed(seed, 4))));
  const int ceiling = s.addMaterial(s.addTexture(plasterTexture(textureSeed(seed, 5), {0.9f, 0.9f, 0.88f}, 0.12f, 0.008)));
  const int wood_texture = s.addTexture(woodTexture(textureSeed(seed, 6), {0.6f, 0.4f, 0.22f}));
  const int wood = s.addMaterial(wood_texture);
  const int wood_dark = s.addMaterial(wood_texture, {0.6f, 0.55f, 0.5f});
  const int white_wood = s.addMaterial(s.addTexture(woodTexture(textureSeed(seed, 7), {0.85f, 0.83f, 0.78f})));
  const int cardboard = s.addMaterial(s.addTexture(cardboardTexture(textureSeed(seed, 8))));
  const int books = s.addMaterial(s.addTexture(booksTexture(textureSeed(seed, 9))));
  const int red_paint = s.addMaterial(s.addTexture(paintedTexture(textureSeed(seed, 10), {0.75f, 0.2f, 0.15f})));
  const int green_paint = s.addMaterial(s.addTexture(paintedTexture(textureSeed(seed, 11), {0.25f, 0.6f, 0.3f})));
  const int painting = s.addMaterial(s.addTexture(posterTexture(textureSeed(seed, 12), 512, 384, 0.002)));
  const int wall_poster = s.addTexture(posterTexture(textureSeed(seed, 13), 512, 384, 0.0025));
  const int rug = s.addTexture(rugTexture(textureSeed(seed, 14)));

  const double X = 2.0, Y = 2.5, H = 2.6;
  // Floor with a rug under the table (a decal: flat, so it adds texture but no geometry).
  s.addQuad({-X, -Y, 0}, {2 * X, 0, 0}, {0, 2 * Y, 0}, Vector3d::UnitZ(), planks, rug, Vector2d(1.0, 2.4));
  s.addQuad({-X, -Y, H}, {2 * X, 0, 0}, {0, 2 * Y, 0}, -Vector3d::UnitZ(), ceiling);
  // Far wall (+y) with a poster above the table, near wall (-y), side walls.
  s.addQuad({-X, Y, 0}, {2 * X, 0, 0}, {0, 0, H}, -Vector3d::UnitY(), wallpaper, wall_poster, Vector2d(2.2, 1.2));
  s.addQuad({-X, -Y, 0}, {2 * X, 0, 0}, {0, 0, H}, Vector3d::UnitY(), plaster);
  s.addQuad({X, -Y, 0}, {0, 2 * Y, 0}, {0, 0, H}, -Vector3d::UnitX(), plaster_blue);
  s.addQuad({-X, -Y, 0}, {0, 2 * Y, 0}, {0, 0, H}, Vector3d::UnitX(), wallpaper);

  // Table, top at z = 0.76.
  s.addBox({0, 1.4, 0.74}, {0.7, 0.4, 0.02}, 0.0, wood);
  for (const double lx : {-0.64, 0.64})
    for (const double ly : {1.4 - 0.34, 1.4 + 0.34}) s.addBox({lx, ly, 0.36}, {0.025, 0.025, 0.36}, 0.0, wood_dark);
  // Things on the table.
  s.addBox({-0.35, 1.3, 0.86}, {0.15, 0.1, 0.1}, 0.3, cardboard);
  s.addBox({0.3, 1.55, 0.82}, {0.12, 0.18, 0.06}, -0.5, books);
  s.addCylinder({0.05, 1.2, 0.76}, 0.06, 0.25, red_paint);
  s.addSphere({0.45, 1.15, 0.85}, 0.09, green_paint);

  // Cabinet against the +x wall, with two protruding doors and handles.
  s.addBox({1.775, -0.9, 0.9}, {0.225, 0.6, 0.9}, 0.0, white_wood);
  for (const double dy : {-0.3, 0.3}) {
    s.addBox({1.54, -0.9 + dy, 0.95}, {0.01, 0.28, 0.8}, 0.0, white_wood);
    s.addBox({1.52, -0.9 + dy * 0.2, 1.0}, {0.015, 0.012, 0.08}, 0.0, wood_dark);
  }
  // Framed picture on the +x wall.
  s.addBox({1.98, 0.9, 1.45}, {0.02, 0.5, 0.35}, 0.0, painting);

  // Shelves against the -x wall: two sides, five boards, books and objects.
  for (const double sy : {-1.8, -0.6}) s.addBox({-1.825, sy, 1.0}, {0.175, 0.015, 1.0}, 0.0, wood);
  for (const double bz : {0.03, 0.5, 1.0, 1.5, 1.97}) s.addBox({-1.825, -1.2, bz}, {0.175, 0.585, 0.015}, 0.0, wood);
  s.addBox({-1.85, -1.45, 0.5 + 0.015 + 0.12}, {0.12, 0.3, 0.12}, 0.0, books);
  s.addBox({-1.86, -0.95, 1.0 + 0.015 + 0.14}, {0.11, 0.25, 0.14}, 0.0, books);
  s.addBox({-1.8, -1.1, 1.5 + 0.015 + 0.1}, {0.12, 0.12, 0.1}, 0.4, cardboard);
  s.addCylinder({-1.8, -1.6, 1.515}, 0.07, 0.3, red_paint);
  s.addSphere({-1.82, -0.85, 1.615}, 0.1, green_paint);

  // Sideboard against the -y wall with a lamp and a box on it.
  s.addBox({-0.4, -2.3, 0.45}, {0.8, 0.2, 0.45}, 0.0, wood_dark);
  s.addCylinder({-0.9, -2.3, 0.9}, 0.03, 0.45, wood_dark);
  s.addCylinder({-0.9, -2.3, 0.9}, 0.12, 0.03, wood_dark);
  s.addSphere({-0.9, -2.3, 1.5}, 0.16, plaster);
  s.addBox({0.1, -2.32, 1.05}, {0.12, 0.1, 0.15}, -0.25, cardboard);

  // Stacked boxes in the +x +y corner, a bin, a stool.
  s.addBox({1.35, 2.05, 0.2}, {0.3, 0.25, 0.2}, 0.35, cardboard);
  s.addBox({1.3, 2.0, 0.55}, {0.2, 0.18, 0.15}, -0.2, cardboard);
  s.addCylinder({-1.5, 1.9, 0}, 0.18, 0.45, green_paint);
  s.addCylinder({-1.1, 0.7, 0}, 0.25, 0.42, red_paint);

  s.lights = {{{0.0, 0.6, 2.1}, 0.6, 2.5}, {{0.6, -1.4, 2.1}, 0.4, 2.5}};
  s.ambient = 0.3;
  return scene;
}

/// One flat wall (the plane y = 0, 16 m x 10 m, so even fast rotations see it) carrying a large, richly
/// textured poster. No other geometry: point-to-plane ICP is unconstrained along the plane here.
std::shared_ptr<Scene> buildPoster(std::uint64_t seed) {
  auto scene = std::make_shared<Scene>();
  scene->name = "poster";
  Scene& s = *scene;
  const int wall = s.addMaterial(s.addTexture(plasterTexture(textureSeed(seed, 1), {0.7f, 0.68f, 0.62f}, 0.35f, 0.004)));
  const Texture poster_texture = posterTexture(textureSeed(seed, 2), 1024, 768, 0.0024);
  const Vector2d poster_size(poster_texture.widthMetres(), poster_texture.heightMetres());
  const int poster = s.addTexture(poster_texture);
  const Vector3d corner(-8, 0, -4);
  const Vector2d poster_centre(8.0, 4.0 + 1.5);  // world (0, 0, 1.5) in the wall's surface coordinates
  s.addQuad(corner, {16, 0, 0}, {0, 0, 10}, -Vector3d::UnitY(), wall, poster, poster_centre - poster_size / 2);
  s.lights = {{{0.6, -2.5, 2.8}, 0.8, 3.0}};
  s.ambient = 0.35;
  return scene;
}

/// A plain corridor along y: 2 m wide, 2.5 m high, 14 m long, faintly textured flat walls. Looking along it
/// the only geometry is four parallel planes (the end walls are beyond the Kinect range from the camera).
std::shared_ptr<Scene> buildCorridor(std::uint64_t seed) {
  auto scene = std::make_shared<Scene>();
  scene->name = "corridor";
  Scene& s = *scene;
  const int walls = s.addMaterial(s.addTexture(plasterTexture(textureSeed(seed, 1), {0.8f, 0.8f, 0.75f}, 0.05f, 0.008)));
  const int floor = s.addMaterial(s.addTexture(plasterTexture(textureSeed(seed, 2), {0.45f, 0.45f, 0.48f}, 0.06f, 0.008)));
  const int ceiling = s.addMaterial(s.addTexture(plasterTexture(textureSeed(seed, 3), {0.9f, 0.9f, 0.9f}, 0.03f, 0.008)));
  const double X = 1.0, Y = 7.0, H = 2.5;
  s.addQuad({-X, -Y, 0}, {2 * X, 0, 0}, {0, 2 * Y, 0}, Vector3d::UnitZ(), floor);
  s.addQuad({-X, -Y, H}, {2 * X, 0, 0}, {0, 2 * Y, 0}, -Vector3d::UnitZ(), ceiling);
  s.addQuad({X, -Y, 0}, {0, 2 * Y, 0}, {0, 0, H}, -Vector3d::UnitX(), walls);
  s.addQuad({-X, -Y, 0}, {0, 2 * Y, 0}, {0, 0, H}, Vector3d::UnitX(), walls);
  s.addQuad({-X, Y, 0}, {2 * X, 0, 0}, {0, 0, H}, -Vector3d::UnitY(), walls);
  s.addQuad({-X, -Y, 0}, {2 * X, 0, 0}, {0, 0, H}, Vector3d::UnitY(), walls);
  for (int i = -2; i <= 2; ++i) s.lights.push_back({{0.0, 3.0 * i, 1.9}, 0.35, 2.0});
  s.ambient = 0.35;
  return scene;
}

/// The furnished room with a person-sized box (0.44 x 0.26 x 1.7 m, textured like clothes) walking an
/// ellipse between the camera and the table at up to ~0.75 m/s, turning to face where it walks: 1.1-1.4 m
/// from the camera's home it covers about 15-30 % of the view. The room is exactly "room"
/// (same textures, same layout), so the two scenes differ only by the mover.
std::shared_ptr<Scene> buildRoomMover(std::uint64_t seed) {
  auto scene = buildRoom(seed);
  scene->name = "room-mover";
  Scene& s = *scene;
  const int clothes = s.addMaterial(s.addTexture(posterTexture(textureSeed(seed, 15), 128, 512, 0.004)), {0.9f, 0.8f, 0.9f});
  Mover person;
  person.half_extents = Vector3d(0.22, 0.13, 0.85);
  person.material = clothes;
  person.centre = Vector2d(0.0, 0.62);
  person.radii = Vector2d(0.55, 0.15);
  person.period_s = 5.0;
  person.phase = -1.5707963267948966;  // starts in the middle, nearest the camera, walking left at full speed
  s.movers.push_back(person);
  return scene;
}

/// Where the camera stands and looks in each scene, and how far hand-held motion may wander.
struct Rig {
  Vector3d home;
  double yaw = 0, pitch = 0;
  Vector3d max_offset;  ///< |x|, |y|, |z| bounds of the hand-held wander (m)
  Vector3d max_angle;   ///< |yaw|, |pitch|, |roll| bounds of the hand-held wander (rad)
};

Rig rigFor(const std::string& scene) {
  if (scene == "room") return {{0.0, -0.6, 1.45}, 0.0, -0.25, {0.4, 0.3, 0.12}, {0.6, 0.15, 0.08}};
  if (scene == "poster") return {{0.0, -1.4, 1.5}, 0.0, 0.0, {0.25, 0.2, 0.15}, {0.12, 0.1, 0.06}};
  return {{0.15, -2.0, 1.5}, 0.0, -0.05, {0.2, 0.5, 0.1}, {0.2, 0.1, 0.05}};  // corridor
}

struct Sinusoid {
  double amplitude, frequency_hz, phase;
  double at(double t) const { return amplitude * std::sin(2 * kPi * frequency_hz * t + phase); }
};

/// Three sinusoids from slow to brisk, each contributing `speed` peak velocity, the sum bounded by `bound`.
std::vector<Sinusoid> wander(Rng& rng, double speed, double bound) {
  std::vector<Sinusoid> terms;
  for (int i = 0; i < 3; ++i) {
    const double f = 0.05 * std::pow(2.2, i) * rng.uniform(1.0, 1.5);
    terms.push_back({std::min(bound / 3.0, speed / (2 * kPi * f)), f, rng.uniform(0, 2 * kPi)});
  }
  return terms;
}

double sum(const std::vector<Sinusoid>& terms, double t) {
  double v = 0;
  for (const auto& s : terms) v += s.at(t);
  return v;
}

Trajectory handheld(const Rig& rig, const std::vector<double>& stamps, std::uint64_t seed) {
  Rng rng(hashOf(seed, 0x4A4Du));
  std::vector<std::vector<Sinusoid>> dof;
  for (int i = 0; i < 3; ++i) dof.push_back(wander(rng, 0.04, rig.max_offset[i]));   // ~4 cm/s per term
  for (int i = 0; i < 3; ++i) dof.push_back(wander(rng, 0.06, rig.max_angle[i]));    // ~3.4 deg/s per term
  Trajectory out;
  for (const double stamp : stamps) {
    const double t = stamp - stamps.front();
    const Vector3d p = rig.home + Vector3d(sum(dof[0], t), sum(dof[1], t), sum(dof[2], t));
    out.push_back({stamp, poseFromAngles(p, rig.yaw + sum(dof[3], t), rig.pitch + sum(dof[4], t), sum(dof[5], t))});
  }
  return out;
}

Trajectory fastRotation(const Rig& rig, const std::vector<double>& stamps, std::uint64_t seed) {
  Rng rng(hashOf(seed, 0xFA57u));
  // Peak angular rates 1.6 (yaw), 0.9 (pitch), 1.2 (roll) rad/s, as in TUM fr1/360-style sweeps.
  auto rate = [&](double peak, double f_lo, double f_hi) {
    const double f = rng.uniform(f_lo, f_hi);
    return Sinusoid{peak / (2 * kPi * f), f, rng.uniform(0, 2 * kPi)};
  };
  const Sinusoid yaw = rate(1.6, 0.5, 0.65), pitch = rate(0.9, 0.6, 0.8), roll = rate(1.2, 0.55, 0.75);
  std::vector<Sinusoid> jitter;  // the hand holding the camera still, to about a centimetre
  for (int i = 0; i < 3; ++i) jitter.push_back({0.008, rng.uniform(0.4, 0.9), rng.uniform(0, 2 * kPi)});
  Trajectory out;
  for (const double stamp : stamps) {
    const double t = stamp - stamps.front();
    const Vector3d p = rig.home + Vector3d(jitter[0].at(t), jitter[1].at(t), jitter[2].at(t));
    out.push_back({stamp, poseFromAngles(p, rig.yaw + yaw.at(t), rig.pitch + pitch.at(t), roll.at(t))});
  }
  return out;
}

double lookYaw(const Vector3d& direction) { return std::atan2(-direction.x(), direction.y()); }
double lookPitch(const Vector3d& direction) { return std::atan2(direction.z(), direction.head<2>().norm()); }

/// A closed path: every pose is a 1-periodic function of s = k / (N - 1), and the last frame uses s = 0
/// exactly, so it returns bit-exactly to the first pose. The path's size scales with the duration so speeds
/// stay hand-held (<= ~0.3 m/s, <= ~0.6 rad/s) for any frame count.
Trajectory loop(const std::string& scene, const Rig& rig, const std::vector<double>& stamps, std::uint64_t seed) {
  Rng rng(hashOf(seed, 0x100Bu));
  const std::size_t n = stamps.size();
  const double duration = n > 1 ? stamps.back() - stamps.front() : 1.0;
  const double max_speed = 0.3, max_rate = 0.6;
  const double path_radius = max_speed * duration / (2 * kPi);
  const double ph1 = rng.uniform(0, 2 * kPi), ph2 = rng.uniform(0, 2 * kPi);
  const double direction = rng.uniform() < 0.5 ? 1.0 : -1.0;
  Trajectory out;
  for (std::size_t k = 0; k < n; ++k) {
    const double s = (n > 1 && k + 1 < n) ? static_cast<double>(k) / static_cast<double>(n - 1) : 0.0;
    const double phi = 2 * kPi * s * direction;
    Vector3d p;
    double yaw, pitch, roll = 0.04 * std::sin(2 * kPi * s + ph2);
    if (scene == "room") {
      const Vector3d centre(0.0, -0.3, rig.home.z());
      if (2 * kPi / duration <= max_rate) {
        // Long enough for a full turn: orbit the middle of the room looking outwards at every wall.
        const double r = std::min(0.8, path_radius);
        yaw = rig.yaw + phi;
        p = centre + Vector3d(-r * std::sin(yaw), r * std::cos(yaw), 0.05 * std::sin(2 * phi + ph1));
        pitch = -0.15 + 0.08 * std::sin(2 * phi + ph2);
      } else {
        // Short: a circle through the home position while the view sweeps left and right and back.
        const double r = std::min(0.5, path_radius);
        p = rig.home + Vector3d(r * std::sin(phi), 0.6 * r * (std::cos(phi) - 1), 0.03 * std::sin(2 * phi + ph1));
        yaw = rig.yaw + max_rate * duration / (2 * kPi) * std::sin(phi);
        pitch = rig.pitch + 0.05 * std::sin(2 * phi + ph2);
      }
    } else if (scene == "poster") {
      // A circle parallel to the wall, always looking at the poster's centre.
      const double r = std::min(0.5, path_radius);
      p = rig.home + Vector3d(r * std::sin(phi), 0.3 * r * (1 - std::cos(2 * phi)), 0.7 * r * (std::cos(phi) - 1));
      const Vector3d target(0.0, 0.0, 1.5);
      yaw = lookYaw(target - p);
      pitch = lookPitch(target - p);
    } else {
      // Corridor: walk down one side and back up the other, facing along it.
      const double r = std::min(1.5, path_radius);
      p = rig.home + Vector3d(0.3 * std::sin(phi) * std::min(1.0, r / 0.5), r * (1 - std::cos(phi)), 0.03 * std::sin(2 * phi + ph1));
      yaw = rig.yaw + 0.12 * std::sin(phi);
      pitch = rig.pitch + 0.05 * std::sin(2 * phi + ph2);
    }
    out.push_back({stamps[k], poseFromAngles(p, yaw, pitch, roll)});
  }
  return out;
}

}  // namespace

Eigen::Isometry3d poseFromAngles(const Vector3d& position, double yaw, double pitch, double roll) {
  // Camera looking along world +y with x right and y down (world z up): columns are the camera axes.
  Eigen::Matrix3d R0;
  R0 << 1, 0, 0,  //
      0, 0, 1,    //
      0, -1, 0;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Vector3d::UnitZ()).toRotationMatrix() *
               Eigen::AngleAxisd(pitch, Vector3d::UnitX()).toRotationMatrix() * R0 *
               Eigen::AngleAxisd(roll, Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = position;
  return T;
}

std::shared_ptr<Scene> buildScene(const std::string& name, std::uint64_t seed) {
  if (name == "room") return buildRoom(seed);
  if (name == "poster") return buildPoster(seed);
  if (name == "corridor") return buildCorridor(seed);
  if (name == "room-mover") return buildRoomMover(seed);
  fail("synth: unknown scene '{}' (choose room, poster, corridor or room-mover)", name);
}

Trajectory buildTrajectory(const std::string& scene_name, const std::string& trajectory,
                           const std::vector<double>& stamps, std::uint64_t seed) {
  // The room with a mover is filmed exactly like the room.
  const std::string scene = scene_name == "room-mover" ? "room" : scene_name;
  const Rig rig = rigFor(scene);
  if (trajectory == "handheld") return handheld(rig, stamps, seed);
  if (trajectory == "fast-rotation") return fastRotation(rig, stamps, seed);
  if (trajectory == "loop") return loop(scene, rig, stamps, seed);
  fail("synth: unknown trajectory '{}' (choose handheld, fast-rotation or loop)", trajectory);
}

}  // namespace rgbdslam::synth::detail
