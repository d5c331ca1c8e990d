#pragma once
// Organised-depth preprocessing shared by the projective trackers (KinectFusion, Newcombe et al. 2011,
// Sect. 3.2 "Surface measurement"): bilateral filtering, a depth pyramid, vertex and normal maps.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <span>
#include <vector>

#include "rgbdslam/core/camera.h"
#include "rgbdslam/core/image.h"

namespace rgbdslam {

using VertexMap = Image<Eigen::Vector3f>;  ///< camera-frame points; z == 0 marks "no point"
using NormalMap = Image<Eigen::Vector3f>;  ///< unit normals facing the camera; zero marks "no normal"

inline bool validVertex(const Eigen::Vector3f& v) { return v.z() > 0.0f; }
inline bool validNormal(const Eigen::Vector3f& n) { return n.squaredNorm() > 0.5f; }

struct BilateralOptions {
  int radius = 1;              ///< window half-size in pixels (0 disables the filter)
  float sigma_space = 2.0f;    ///< spatial sigma in pixels
  float sigma_depth = 0.03f;   ///< range sigma in metres (KinectFusion uses ~3 cm)
};

/// Edge-preserving bilateral filter of a depth image; invalid pixels stay invalid and are never used.
DepthImage bilateralFilterDepth(const DepthImage& depth, const BilateralOptions& options);

/// Halves resolution: each output pixel averages the valid pixels of its 2x2 block whose depth lies within
/// max_relative_jump x depth of the block's first valid pixel, so depth edges are not blurred into
/// phantom surfaces.
DepthImage downsampleDepth(const DepthImage& depth, float max_relative_jump);
/// The same into `out` (not `depth` itself), reusing its buffer when it has the size already.
void downsampleDepthInto(const DepthImage& depth, float max_relative_jump, DepthImage& out);

/// Back-projects every valid pixel (ideal pinhole model: undistort the image first).
VertexMap computeVertexMap(const DepthImage& depth, const PinholeCamera& camera);
/// The same into `vertices`, reusing its buffer when it has the size already.
void computeVertexMapInto(const DepthImage& depth, const PinholeCamera& camera, VertexMap& vertices);

/// Normals from the cross product of central differences of the vertex map, oriented towards the camera.
/// A normal is invalid where a neighbour is missing or differs by more than max_relative_jump x depth
/// (relative, because the depth step between pixels on a slanted surface grows with distance).
NormalMap computeNormalMap(const VertexMap& vertices, float max_relative_jump);
/// The same into `normals` (not `vertices` itself), reusing its buffer when it has the size already.
void computeNormalMapInto(const VertexMap& vertices, float max_relative_jump, NormalMap& normals);
/// The plain Eigen loop computeNormalMap's row kernels are tested against (bit-identical).
NormalMap computeNormalMapReference(const VertexMap& vertices, float max_relative_jump);

struct PyramidOptions {
  int levels = 3;                 ///< level 0 is full resolution
  float max_depth_jump = 0.05f;   ///< relative depth step treated as a discontinuity at level 0 (x2 per level)
  BilateralOptions bilateral;     ///< applied to level 0 before anything else
  float min_depth = 0.1f;         ///< depths outside [min_depth, max_depth] are discarded
  float max_depth = 4.0f;
};

struct PyramidLevel {
  PinholeCamera camera;
  DepthImage depth;
  VertexMap vertices;
  NormalMap normals;
  GreyImage intensity;  ///< luma in [0, 1] for a photometric term; empty unless addIntensityPyramid() filled it
  int map_stride = 1;   ///< vertices and normals hold values on every map_stride-th row and column only (zero elsewhere)
};

struct FramePyramid {
  std::vector<PyramidLevel> levels;
};

/// Builds the pyramid from a depth image in metres (0 = invalid) and its ideal camera. With `strides`, level l's
/// vertex and normal maps are filled on every strides[l]-th row and column only (zero elsewhere; the same values
/// there), for a consumer that reads no other pixel (a strided projective ICP: ProjectiveIcpOptions::level_strides).
FramePyramid buildFramePyramid(const DepthImage& depth, const PinholeCamera& camera, const PyramidOptions& options,
                               std::span<const int> strides = {});
/// The same into `pyramid`, whose strided vertex and normal maps of the same size and stride are overwritten on
/// their grid only (their other pixels are zero already): a tracker's per-frame buffer then costs no allocation
/// and no clearing of full-size maps. Each level's `intensity` is left as it was, a buffer for the caller's
/// addIntensityPyramid / addCoarseIntensityLevels; a caller whose frame has no luma clears it.
void buildFramePyramidInto(FramePyramid& pyramid, const DepthImage& depth, const PinholeCamera& camera,
                           const PyramidOptions& options, std::span<const int> strides = {});

/// Fills every level's `intensity`: level 0 is `grey` (the size of level 0), each coarser level the 2x2 mean
/// of the finer one. Throws Error for a size mismatch.
void addIntensityPyramid(FramePyramid& pyramid, const GreyImage& grey);
/// The same with level 0's `intensity` already filled (the size of level 0): the coarser levels from it, in
/// the buffers they had (a tracker's pyramid reused frame after frame allocates nothing).
void addCoarseIntensityLevels(FramePyramid& pyramid);

}  // namespace rgbdslam
