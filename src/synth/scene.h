#pragma once
// An analytic scene: textured primitives and point lights, ray-cast exactly (no meshes), so depth is the
// closed-form intersection and the ground truth is exact.
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/image.h"
#include "texture.h"

namespace rgbdslam::synth::detail {

enum class Shape { Quad, Box, Cylinder, Sphere };

struct Primitive {
  Shape shape = Shape::Quad;
  // Quad: corner `origin`, unit edges axis_s, axis_t (orthogonal) of lengths size.x(), size.y(); the
  //       normal `normal` (= +-axis_s x axis_t) points to the side it is seen and lit from.
  // Box:  centre `origin`, rotation `rotation` (box -> world), half extents `size`.
  // Cylinder: axis along world z; base centre `origin`, radius, height; closed by caps.
  // Sphere: centre `origin`, radius.
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_s = Eigen::Vector3d::UnitX(), axis_t = Eigen::Vector3d::UnitY();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d size = Eigen::Vector3d::Zero();
  double radius = 0, height = 0;
  int material = 0;
  /// Optional decal (e.g. a poster on a wall): texture index and its corner in surface coordinates.
  int decal = -1;
  Eigen::Vector2d decal_origin = Eigen::Vector2d::Zero();
  Eigen::AlignedBox3d bounds;  ///< world bounding box, for per-frame culling
};

struct Material {
  int texture = 0;
  Eigen::Vector3f tint = Eigen::Vector3f::Ones();
};

struct PointLight {
  Eigen::Vector3d position;
  double intensity = 1.0;
  double falloff_m = 3.0;  ///< irradiance ~ 1 / (1 + (d / falloff)^2)
};

/// The exact render of one view.
struct RenderResult {
  DepthImage depth;             ///< z along the optical axis, metres; 0 where a ray hits nothing
  Image<float> cos_incidence;   ///< |cos| of the angle between ray and normal; 0 where nothing is hit
  ColourImage colour;
  /// Only when extra (moving) primitives were rendered: 1 + the extra primitive's index where it is the
  /// visible surface, 0 elsewhere.
  Image<std::uint8_t> extra_label;
};

/// A rigid box walking through the scene (a stand-in for a person): centre on an ellipse in the floor
/// plane, turning to face where it walks. Pose at time t (seconds from the first frame) is closed-form.
struct Mover {
  Eigen::Vector3d half_extents = Eigen::Vector3d::Zero();  ///< x: shoulders, y: chest depth, z: half height
  int material = 0;
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();  ///< ellipse centre (world x, y)
  Eigen::Vector2d radii = Eigen::Vector2d::Zero();   ///< ellipse semi-axes along world x and y
  double period_s = 1.0;                             ///< one lap
  double phase = 0.0;                                ///< angle on the ellipse at t = 0
  /// T_world_object: box centre, yaw about world z (the box's +y axis points along its velocity).
  Eigen::Isometry3d poseAt(double t) const;
};

class Scene {
 public:
  std::string name;
  std::vector<Texture> textures;
  std::vector<Material> materials;
  std::vector<Primitive> primitives;
  std::vector<PointLight> lights;
  double ambient = 0.3;

  int addTexture(Texture texture);
  int addMaterial(int texture, const Eigen::Vector3f& tint = Eigen::Vector3f::Ones());
  /// Quad with corner, edge vectors (need not be unit) and the side it faces (normal direction hint).
  void addQuad(const Eigen::Vector3d& corner, const Eigen::Vector3d& edge_s, const Eigen::Vector3d& edge_t,
               const Eigen::Vector3d& facing, int material, int decal = -1,
               const Eigen::Vector2d& decal_origin = Eigen::Vector2d::Zero());
  void addBox(const Eigen::Vector3d& centre, const Eigen::Vector3d& half_extents, double yaw, int material);
  /// The primitive addBox would add, without adding it (for moving boxes rendered per frame).
  static Primitive makeBox(const Eigen::Vector3d& centre, const Eigen::Vector3d& half_extents, double yaw,
                           int material);
  void addCylinder(const Eigen::Vector3d& base_centre, double radius, double height, int material);
  void addSphere(const Eigen::Vector3d& centre, double radius, int material);

  std::vector<Mover> movers;  ///< moving boxes; render them by passing moverPrimitives(t) as extras

  /// The movers as box primitives at time t.
  std::vector<Primitive> moverPrimitives(double t) const;

  /// Ray-casts the static primitives plus `extra` ones (the movers at this frame's time); with no extras
  /// the arithmetic is exactly the static scene's.
  RenderResult render(const PinholeCamera& camera, const Eigen::Isometry3d& T_world_cam,
                      const std::vector<Primitive>& extra = {}) const;
};

}  // namespace rgbdslam::synth::detail
