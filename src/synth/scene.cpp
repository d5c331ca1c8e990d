#include "scene.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"

namespace rgbdslam::synth::detail {
namespace {

using Eigen::Vector3d;

constexpr double kMinT = 1e-6;  // rays start at the camera centre; nothing is that close

struct Hit {
  double t = std::numeric_limits<double>::infinity();  // ray parameter = depth, since d.z_cam == 1
  int primitive = -1;
  Vector3d normal = Vector3d::UnitZ();
  double s = 0, u = 0;  // surface coordinates (metres)
};

void intersectQuad(const Primitive& q, int index, const Vector3d& o, const Vector3d& d, Hit& hit) {
  const double denom = q.normal.dot(d);
  if (std::abs(denom) < 1e-12) return;
  const double t = q.normal.dot(q.origin - o) / denom;
  if (t <= kMinT || t >= hit.t) return;
  const Vector3d rel = o + t * d - q.origin;
  const double s = q.axis_s.dot(rel), u = q.axis_t.dot(rel);
  if (s < 0 || u < 0 || s > q.size.x() || u > q.size.y()) return;
  hit = {t, index, q.normal, s, u};
}

void intersectBox(const Primitive& b, int index, const Vector3d& o, const Vector3d& d, Hit& hit) {
  const Vector3d ol = b.rotation.transpose() * (o - b.origin);
  const Vector3d dl = b.rotation.transpose() * d;
  double t_near = -std::numeric_limits<double>::infinity(), t_far = std::numeric_limits<double>::infinity();
  int axis = -1;
  double sign = 0;
  for (int i = 0; i < 3; ++i) {
    if (std::abs(dl[i]) < 1e-15) {
      if (std::abs(ol[i]) > b.size[i]) return;
      continue;
    }
    double t0 = (-b.size[i] - ol[i]) / dl[i], t1 = (b.size[i] - ol[i]) / dl[i];
    double entry_sign = -1;  // entering through the -h face
    if (t0 > t1) {
      std::swap(t0, t1);
      entry_sign = 1;
    }
    if (t0 > t_near) {
      t_near = t0;
      axis = i;
      sign = entry_sign;
    }
    t_far = std::min(t_far, t1);
    if (t_near > t_far) return;
  }
  if (axis < 0 || t_near <= kMinT || t_near >= hit.t) return;  // camera inside a box is never rendered
  const Vector3d pl = ol + t_near * dl;
  const int j = axis == 0 ? 1 : 0, k = axis == 2 ? 1 : 2;
  Vector3d nl = Vector3d::Zero();
  nl[axis] = sign;
  hit = {t_near, index, b.rotation * nl, pl[j] + b.size[j], pl[k] + b.size[k]};
}

void intersectCylinder(const Primitive& c, int index, const Vector3d& o, const Vector3d& d, Hit& hit) {
  const double ex = o.x() - c.origin.x(), ey = o.y() - c.origin.y();
  const double z0 = c.origin.z(), z1 = c.origin.z() + c.height;
  const double a = d.x() * d.x() + d.y() * d.y();
  const double b = 2 * (ex * d.x() + ey * d.y());
  const double cc = ex * ex + ey * ey - c.radius * c.radius;
  if (a > 1e-15) {
    const double disc = b * b - 4 * a * cc;
    if (disc < 0) return;
    const double t = (-b - std::sqrt(disc)) / (2 * a);  // entry through the side (the camera is outside)
    const double z = o.z() + t * d.z();
    if (t > kMinT && t < hit.t && z >= z0 && z <= z1) {
      const double px = ex + t * d.x(), py = ey + t * d.y();
      hit = {t, index, Vector3d(px, py, 0) / c.radius, std::atan2(py, px) * c.radius, z - z0};
    }
  }
  if (std::abs(d.z()) > 1e-15) {
    for (const double zc : {z0, z1}) {
      const double t = (zc - o.z()) / d.z();
      if (t <= kMinT || t >= hit.t) continue;
      const double px = ex + t * d.x(), py = ey + t * d.y();
      if (px * px + py * py > c.radius * c.radius) continue;
      hit = {t, index, Vector3d(0, 0, zc == z1 ? 1.0 : -1.0), px + c.radius, py + c.radius};
    }
  }
}

void intersectSphere(const Primitive& sp, int index, const Vector3d& o, const Vector3d& d, Hit& hit) {
  const Vector3d e = o - sp.origin;
  const double a = d.squaredNorm(), b = 2 * e.dot(d), c = e.squaredNorm() - sp.radius * sp.radius;
  const double disc = b * b - 4 * a * c;
  if (disc < 0) return;
  const double t = (-b - std::sqrt(disc)) / (2 * a);
  if (t <= kMinT || t >= hit.t) return;
  const Vector3d n = (e + t * d) / sp.radius;
  hit = {t, index, n, std::atan2(n.y(), n.x()) * sp.radius, sp.radius * std::acos(std::clamp(n.z(), -1.0, 1.0))};
}

struct ScreenRect {
  int u0 = 0, u1 = -1, v0 = 0, v1 = -1;
};

/// Conservative image-space bounds of a world box: the projection of a convex set in front of the camera is
/// inside the hull of its projected corners; a box reaching behind the camera covers the whole image.
ScreenRect screenBounds(const Eigen::AlignedBox3d& box, const PinholeCamera& camera, const Eigen::Isometry3d& T_cam_world) {
  constexpr double near = 1e-3;
  double umin = 1e300, umax = -1e300, vmin = 1e300, vmax = -1e300;
  int behind = 0;
  for (int corner = 0; corner < 8; ++corner) {
    const Vector3d p = T_cam_world * box.corner(static_cast<Eigen::AlignedBox3d::CornerType>(corner));
    if (p.z() < near) {
      ++behind;
      continue;
    }
    const Eigen::Vector2d uv = camera.project(p);
    umin = std::min(umin, uv.x()), umax = std::max(umax, uv.x());
    vmin = std::min(vmin, uv.y()), vmax = std::max(vmax, uv.y());
  }
  if (behind == 8) return {};
  if (behind > 0) return {0, camera.width - 1, 0, camera.height - 1};
  ScreenRect r;
  r.u0 = static_cast<int>(std::max(std::floor(umin) - 1, 0.0));
  r.u1 = static_cast<int>(std::min(std::ceil(umax) + 1, camera.width - 1.0));
  r.v0 = static_cast<int>(std::max(std::floor(vmin) - 1, 0.0));
  r.v1 = static_cast<int>(std::min(std::ceil(vmax) + 1, camera.height - 1.0));
  return r;
}

}  // namespace

int Scene::addTexture(Texture texture) {
  textures.push_back(std::move(texture));
  return static_cast<int>(textures.size()) - 1;
}

int Scene::addMaterial(int texture, const Eigen::Vector3f& tint) {
  materials.push_back({texture, tint});
  return static_cast<int>(materials.size()) - 1;
}

void Scene::addQuad(const Vector3d& corner, const Vector3d& edge_s, const Vector3d& edge_t, const Vector3d& facing,
                    int material, int decal, const Eigen::Vector2d& decal_origin) {
  Primitive q;
  q.shape = Shape::Quad;
  q.origin = corner;
  q.axis_s = edge_s.normalized();
  q.axis_t = edge_t.normalized();
  q.size = Vector3d(edge_s.norm(), edge_t.norm(), 0);
  q.normal = q.axis_s.cross(q.axis_t);
  if (q.normal.dot(facing) < 0) q.normal = -q.normal;
  q.material = material;
  q.decal = decal;
  q.decal_origin = decal_origin;
  q.bounds.setEmpty();
  for (const Vector3d& p : {corner, Vector3d(corner + edge_s), Vector3d(corner + edge_t), Vector3d(corner + edge_s + edge_t)})
    q.bounds.extend(p);
  primitives.push_back(q);
}

void Scene::addBox(const Vector3d& centre, const Vector3d& half_extents, double yaw, int material) {
  primitives.push_back(makeBox(centre, half_extents, yaw, material));
}

Primitive Scene::makeBox(const Vector3d& centre, const Vector3d& half_extents, double yaw, int material) {
  Primitive b;
  b.shape = Shape::Box;
  b.origin = centre;
  b.rotation = Eigen::AngleAxisd(yaw, Vector3d::UnitZ()).toRotationMatrix();
  b.size = half_extents;
  b.material = material;
  b.bounds.setEmpty();
  for (int i = 0; i < 8; ++i) {
    const Vector3d local((i & 1) ? half_extents.x() : -half_extents.x(), (i & 2) ? half_extents.y() : -half_extents.y(),
                         (i & 4) ? half_extents.z() : -half_extents.z());
    b.bounds.extend(centre + b.rotation * local);
  }
  return b;
}

Eigen::Isometry3d Mover::poseAt(double t) const {
  constexpr double kTwoPi = 6.283185307179586;
  const double w = kTwoPi / period_s, a = w * t + phase;
  const Vector3d position(centre.x() - radii.x() * std::cos(a), centre.y() + radii.y() * std::sin(a), half_extents.z());
  const double vx = radii.x() * w * std::sin(a), vy = radii.y() * w * std::cos(a);
  // Local +y (chest direction) along the velocity: yaw rotates +y onto (vx, vy).
  const double yaw = std::atan2(vy, vx) - kTwoPi / 4;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = position;
  return T;
}

std::vector<Primitive> Scene::moverPrimitives(double t) const {
  std::vector<Primitive> out;
  for (const Mover& m : movers) {
    const Eigen::Isometry3d T = m.poseAt(t);
    const Eigen::Matrix3d R = T.linear();
    out.push_back(makeBox(T.translation(), m.half_extents, std::atan2(R(1, 0), R(0, 0)), m.material));
  }
  return out;
}

void Scene::addCylinder(const Vector3d& base_centre, double radius, double height, int material) {
  Primitive c;
  c.shape = Shape::Cylinder;
  c.origin = base_centre;
  c.radius = radius;
  c.height = height;
  c.material = material;
  c.bounds = Eigen::AlignedBox3d(base_centre - Vector3d(radius, radius, 0), base_centre + Vector3d(radius, radius, height));
  primitives.push_back(c);
}

void Scene::addSphere(const Vector3d& centre, double radius, int material) {
  Primitive s;
  s.shape = Shape::Sphere;
  s.origin = centre;
  s.radius = radius;
  s.material = material;
  s.bounds = Eigen::AlignedBox3d(centre - Vector3d::Constant(radius), centre + Vector3d::Constant(radius));
  primitives.push_back(s);
}

RenderResult Scene::render(const PinholeCamera& camera, const Eigen::Isometry3d& T_world_cam,
                           const std::vector<Primitive>& extra) const {
  if (!camera.valid() || !camera.distortion.isZero()) fail("synth: the renderer needs an ideal pinhole camera");
  if (extra.size() > 250) fail("synth: at most 250 moving primitives, got {}", extra.size());
  const int width = camera.width, height = camera.height;
  RenderResult out{DepthImage(width, height, 0.0f), Image<float>(width, height, 0.0f), ColourImage(width, height), {}};
  // Static primitives first, extras after them, so the static scenes' loops are unchanged.
  std::vector<Primitive> with_extra;
  if (!extra.empty()) {
    with_extra = primitives;
    with_extra.insert(with_extra.end(), extra.begin(), extra.end());
    out.extra_label = Image<std::uint8_t>(width, height, 0);
  }
  const std::vector<Primitive>& primitives = extra.empty() ? this->primitives : with_extra;
  const int first_extra = static_cast<int>(this->primitives.size());

  const Eigen::Isometry3d T_cam_world = T_world_cam.inverse();
  std::vector<ScreenRect> rects(primitives.size());
  for (std::size_t i = 0; i < primitives.size(); ++i) rects[i] = screenBounds(primitives[i].bounds, camera, T_cam_world);

  const Vector3d o = T_world_cam.translation();
  const Eigen::Matrix3d R = T_world_cam.linear();
  const double inv_fx = 1.0 / camera.fx;

  parallelFor(
      0, height,
      [&](int v) {
        std::vector<int> candidates;
        for (std::size_t i = 0; i < primitives.size(); ++i)
          if (rects[i].v0 <= v && v <= rects[i].v1) candidates.push_back(static_cast<int>(i));
        const double yn = (v - camera.cy) / camera.fy;
        const Vector3d row_dir = R.col(1) * yn + R.col(2);
        float* depth_row = out.depth.row(v);
        float* cos_row = out.cos_incidence.row(v);
        Rgb8* colour_row = out.colour.row(v);
        for (int u = 0; u < width; ++u) {
          const Vector3d d = R.col(0) * ((u - camera.cx) * inv_fx) + row_dir;  // z_cam component is exactly 1
          Hit hit;
          for (const int i : candidates) {
            if (u < rects[i].u0 || u > rects[i].u1) continue;
            const Primitive& p = primitives[i];
            switch (p.shape) {
              case Shape::Quad: intersectQuad(p, i, o, d, hit); break;
              case Shape::Box: intersectBox(p, i, o, d, hit); break;
              case Shape::Cylinder: intersectCylinder(p, i, o, d, hit); break;
              case Shape::Sphere: intersectSphere(p, i, o, d, hit); break;
            }
          }
          if (hit.primitive < 0) continue;
          if (hit.primitive >= first_extra)
            out.extra_label.row(v)[u] = static_cast<std::uint8_t>(1 + hit.primitive - first_extra);
          const Primitive& p = primitives[hit.primitive];
          const double cos_incidence = std::abs(hit.normal.dot(d)) / d.norm();
          depth_row[u] = static_cast<float>(hit.t);
          cos_row[u] = static_cast<float>(cos_incidence);

          // Albedo: mip level from the pixel footprint on the surface, stretched by the incidence angle.
          const double footprint = hit.t * inv_fx / std::sqrt(std::max(cos_incidence, 0.05));
          const Material& material = materials[p.material];
          Eigen::Vector3f albedo;
          bool on_decal = false;
          if (p.decal >= 0) {
            const Texture& decal = textures[p.decal];
            const double ds = hit.s - p.decal_origin.x(), dt = hit.u - p.decal_origin.y();
            if (ds >= 0 && dt >= 0 && ds < decal.widthMetres() && dt < decal.heightMetres()) {
              albedo = decal.sample(ds, dt, footprint);
              on_decal = true;
            }
          }
          if (!on_decal) albedo = textures[material.texture].sample(hit.s, hit.u, footprint).cwiseProduct(material.tint);

          // Lambert: view-independent, so a surface point has the same colour in every frame.
          const Vector3d point = o + hit.t * d;
          double irradiance = ambient;
          for (const PointLight& light : lights) {
            const Vector3d to_light = light.position - point;
            const double distance = to_light.norm();
            const double lambert = hit.normal.dot(to_light) / distance;
            if (lambert > 0)
              irradiance += light.intensity * lambert / (1.0 + (distance / light.falloff_m) * (distance / light.falloff_m));
          }
          auto channel = [&](float a) {
            return static_cast<std::uint8_t>(std::clamp(a * irradiance, 0.0, 1.0) * 255.0 + 0.5);
          };
          colour_row[u] = {channel(albedo.x()), channel(albedo.y()), channel(albedo.z())};
        }
      },
      8);
  return out;
}

}  // namespace rgbdslam::synth::detail
