#pragma once
// The built-in scenes and the camera trajectories adapted to each of them.
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <string>

#include "rgbdslam/io/trajectory.h"
#include "scene.h"

namespace rgbdslam::synth::detail {

/// Builds a scene by name (room | poster | corridor | room-mover); textures depend on the seed, the layout does not.
std::shared_ptr<Scene> buildScene(const std::string& name, std::uint64_t seed);

/// Poses of a named trajectory (handheld | fast-rotation | loop) through a named scene, at the given stamps.
/// `duration` is the time between the first and the last stamp (the loop closes over it).
Trajectory buildTrajectory(const std::string& scene, const std::string& trajectory, const std::vector<double>& stamps,
                           std::uint64_t seed);

/// Camera pose from a position and yaw (about world z, 0 = looking along +y), pitch (+ = up) and roll
/// (about the optical axis). World z is up; camera z forward, x right, y down.
Eigen::Isometry3d poseFromAngles(const Eigen::Vector3d& position, double yaw, double pitch, double roll);

}  // namespace rgbdslam::synth::detail
