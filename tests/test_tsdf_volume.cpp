// TSDF integration, ray casting, swapping and mesh accuracy against analytic and synthetic ground truth.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <set>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/simd.h"
#include "rgbdslam/mapping/tsdf_volume.h"
#include "rgbdslam/mapping/voxel_memory.h"
#include "rgbdslam/synth/generator.h"

using namespace rgbdslam;

namespace {

PinholeCamera vgaCamera() {
  PinholeCamera c;
  c.width = 640;
  c.height = 480;
  c.fx = c.fy = 525.0;
  c.cx = 319.5;
  c.cy = 239.5;
  return c;
}

/// Triangles in a canonical order (each rotated to start at its smallest index, then sorted): the order of
/// blocks in the tiers does not change the surface.
std::vector<std::array<int, 3>> canonical(std::vector<std::array<int, 3>> triangles) {
  for (auto& t : triangles) std::rotate(t.begin(), std::min_element(t.begin(), t.end()), t.end());
  std::sort(triangles.begin(), triangles.end());
  return triangles;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

/// Mean distance from mesh vertices to the true surface: each vertex is checked in the first ground-truth view
/// that sees it unoccluded, as point-to-plane distance to the exact surface point and normal of that pixel.
struct SurfaceError {
  double mean = 0;
  double verified_fraction = 0;
};
SurfaceError meshErrorAgainstScene(const TriangleMesh& mesh, const synth::Generator& gen, const std::vector<int>& views) {
  const PinholeCamera cam = gen.sensor().camera;
  struct View {
    Eigen::Isometry3f T_cam_world;
    VertexMap vertices;
    NormalMap normals;
  };
  std::vector<View> gt;
  for (int k : views) {
    const RgbdFrame f = gen.renderNoiseless(k);
    View v;
    v.T_cam_world = gen.groundTruth()[k].T_world_cam.inverse().cast<float>();
    v.vertices = computeVertexMap(f.depth, cam);
    v.normals = computeNormalMap(v.vertices, 0.05f);
    gt.push_back(std::move(v));
  }
  double sum = 0;
  std::size_t verified = 0;
  for (const auto& p : mesh.vertices) {
    for (const View& v : gt) {
      const Eigen::Vector3f q = v.T_cam_world * p;
      if (q.z() <= 0.1f) continue;
      const int u = int(std::lround(cam.fx * q.x() / q.z() + cam.cx)), w = int(std::lround(cam.fy * q.y() / q.z() + cam.cy));
      if (!v.vertices.inside(u, w)) continue;
      const Eigen::Vector3f& m = v.vertices(u, w);
      const Eigen::Vector3f& n = v.normals(u, w);
      if (!validVertex(m) || !validNormal(n) || std::abs(m.z() - q.z()) > 0.05f) continue;
      sum += std::abs(n.dot(q - m));
      ++verified;
      break;
    }
  }
  return {verified ? sum / verified : 1e9, double(verified) / std::max<std::size_t>(1, mesh.vertices.size())};
}

}  // namespace

TEST(TsdfVolume, SinglePlaneHasItsZeroCrossingAtTheMeasuredDepth) {
  TsdfVolume volume;
  const PinholeCamera cam = vgaCamera();
  Eigen::Isometry3d T_volume_cam = Eigen::Isometry3d::Identity();
  T_volume_cam.translation() = Eigen::Vector3d(0.013, 0.021, -0.3);  // off the voxel grid
  volume.integrate(DepthImage(640, 480, 1.0f), ColourImage(640, 480, Rgb8{50, 100, 150}), cam, T_volume_cam);
  // The plane is at volume z = 0.7; sample the distance along a line through it.
  for (const Eigen::Vector2f& xy : {Eigen::Vector2f(0.013f, 0.021f), Eigen::Vector2f(0.2f, -0.15f)}) {
    float previous_z = 0, previous_d = 0;
    bool found = false;
    for (float z = 0.65f; z < 0.75f; z += 0.0005f) {
      const auto d = volume.signedDistance(Eigen::Vector3f(xy.x(), xy.y(), z));
      ASSERT_TRUE(d.has_value()) << z;
      if (previous_d > 0 && *d <= 0) {
        const float crossing = previous_z + (z - previous_z) * previous_d / (previous_d - *d);
        EXPECT_NEAR(crossing, 0.7f, 1e-3f);
        found = true;
        break;
      }
      previous_z = z;
      previous_d = *d;
    }
    EXPECT_TRUE(found);
    EXPECT_NEAR(*volume.signedDistance(Eigen::Vector3f(xy.x(), xy.y(), 0.68f)), 0.02f, 1e-3f);
    EXPECT_NEAR(*volume.signedDistance(Eigen::Vector3f(xy.x(), xy.y(), 0.72f)), -0.02f, 1e-3f);
    EXPECT_FALSE(volume.signedDistance(Eigen::Vector3f(xy.x(), xy.y(), 0.80f)).has_value());  // beyond the band
  }
  EXPECT_GT(volume.stats().active_blocks, 0u);
}

TEST(TsdfVolume, BadInputIsAnError) {
  TsdfOptions o;
  o.truncation = 0.001f;
  EXPECT_THROW(TsdfVolume{o}, Error);
  TsdfVolume volume;
  EXPECT_THROW(volume.integrate(DepthImage(320, 240, 1.0f), {}, vgaCamera(), Eigen::Isometry3d::Identity()), Error);
}

namespace {

/// The synthetic room's five noiseless frames, fused at their true poses (depth up to 3.5 m).
struct FusedRoom {
  synth::Generator gen{[] {
    synth::SynthOptions so;
    so.frames = 5;
    return so;
  }()};
  TsdfOptions options = [] {
    TsdfOptions o;
    o.max_depth = 3.5f;
    return o;
  }();
  TsdfVolume volume{options};
  std::vector<RgbdFrame> frames;
  FusedRoom() {
    for (int k = 0; k < 5; ++k) {
      frames.push_back(gen.renderNoiseless(k));
      volume.integrate(frames[k].depth, frames[k].colour, gen.sensor().camera, gen.groundTruth()[k].T_world_cam);
    }
  }
};

}  // namespace

TEST(TsdfVolume, RaycastOfIntegratedSyntheticFramesReproducesTheirDepth) {
  const FusedRoom room;
  const synth::Generator& gen = room.gen;
  const TsdfVolume& volume = room.volume;
  const PinholeCamera cam = gen.sensor().camera;
  const RgbdFrame& f = room.frames[2];
  RaycastOptions ro;
  ro.colour = true;
  const RaycastResult r = volume.raycast(cam, gen.groundTruth()[2].T_world_cam, ro);
  std::vector<double> errors;
  std::size_t expected = 0, colour_close = 0;
  for (int v = 0; v < cam.height; ++v)
    for (int u = 0; u < cam.width; ++u) {
      const float d = f.depth(u, v);
      if (!(d > 0.3f && d < 3.3f)) continue;
      ++expected;
      if (r.depth(u, v) > 0) {
        errors.push_back(std::abs(r.depth(u, v) - d));
        const Rgb8 a = r.colour(u, v), b = f.colour(u, v);
        if (std::abs(a.g - b.g) < 40) ++colour_close;
      }
    }
  const double coverage = double(errors.size()) / double(expected);
  std::printf("raycast: coverage %.3f, median |dz| %.5f m\n", coverage, median(errors));
  EXPECT_GT(coverage, 0.95);
  EXPECT_LT(median(errors), 1e-3);
  EXPECT_GT(double(colour_close) / errors.size(), 0.8);
  // The raycast with and without the range image agrees.
  RaycastOptions full = ro;
  full.range_tile = 0;
  const RaycastResult r_full = volume.raycast(cam, gen.groundTruth()[2].T_world_cam, full);
  std::size_t differ = 0, hits = 0;
  for (std::size_t i = 0; i < r.depth.size(); ++i) {
    hits += r_full.depth[i] > 0;
    differ += std::abs(r.depth[i] - r_full.depth[i]) > 1e-3f;
  }
  // Without it rays stride whole empty blocks from the camera and can clip a different block edge first.
  EXPECT_LT(double(differ), 0.02 * double(hits));

  // Rays started from the depth fused at this pose (the tracker's fast path) find the same surface as the full
  // march from the range image's near end, at full and at half resolution of the hint.
  for (const double scale : {1.0, 0.5}) {
    const PinholeCamera c = cam.scaled(scale);
    RaycastOptions plain = ro, hinted = ro;
    hinted.depth_hint = &f.depth;
    const RaycastResult a = volume.raycast(c, gen.groundTruth()[2].T_world_cam, plain);
    const RaycastResult b = volume.raycast(c, gen.groundTruth()[2].T_world_cam, hinted);
    std::size_t hits_a = 0, hits_b = 0, both = 0, close = 0, far = 0;
    std::vector<double> dz;
    for (std::size_t i = 0; i < a.depth.size(); ++i) {
      hits_a += a.depth[i] > 0;
      hits_b += b.depth[i] > 0;
      if (a.depth[i] > 0 && b.depth[i] > 0) {
        ++both;
        close += std::abs(a.depth[i] - b.depth[i]) < 1e-3f;
        far += std::abs(a.depth[i] - b.depth[i]) > 1e-2f;
        dz.push_back(std::abs(a.depth[i] - b.depth[i]));
      }
    }
    std::sort(dz.begin(), dz.end());
    std::printf("depth hint, scale %.1f: hits %zu / %zu, within 1 mm %.4f, over 1 cm %zu, |dz| p99 %.5f m\n", scale,
                hits_b, hits_a, double(close) / double(both), far, dz[dz.size() * 99 / 100]);
    EXPECT_NEAR(double(hits_b), double(hits_a), 0.005 * double(hits_a));
    // The two bracket the crossing from different samples, so false position lands up to ~0.6 mm apart; a
    // few grazing rays meet another surface (a march from the near end can clip a block edge first).
    EXPECT_GT(double(close), 0.99 * double(both));
    EXPECT_LT(double(far), 0.002 * double(both));
  }

  // A hole in the hint: rays whose whole range tile (8 px) lies in it are not cast, rays in tiles the hole only
  // partly covers start from the tile's nearest hint and still meet the surface.
  {
    DepthImage holed = f.depth;
    const int u0 = 200, v0 = 160, side = 64;  // tile-aligned: tiles 25..32 x 20..27 are wholly empty
    for (int v = v0; v < v0 + side; ++v)
      for (int u = u0 - 3; u < u0 + side; ++u) holed(u, v) = 0.0f;  // 3 px into the tiles left of it
    RaycastOptions hinted = ro;
    hinted.depth_hint = &holed;
    const RaycastResult a = volume.raycast(cam, gen.groundTruth()[2].T_world_cam, ro);
    const RaycastResult b = volume.raycast(cam, gen.groundTruth()[2].T_world_cam, hinted);
    std::size_t inside_hits = 0, partial = 0, partial_same = 0;
    for (int v = v0; v < v0 + side; ++v) {
      for (int u = u0; u < u0 + side; ++u) inside_hits += b.depth(u, v) > 0.0f;
      for (int u = u0 - 3; u < u0; ++u)
        if (a.depth(u, v) > 0.0f) {
          ++partial;
          partial_same += std::abs(a.depth(u, v) - b.depth(u, v)) < 1e-3f;
        }
    }
    EXPECT_EQ(inside_hits, 0u);
    ASSERT_GT(partial, 100u);
    EXPECT_GT(double(partial_same), 0.99 * double(partial));
  }
}

namespace {

bool sameRaycast(const RaycastResult& a, const RaycastResult& b) {
  return std::memcmp(a.depth.data(), b.depth.data(), a.depth.size() * sizeof(float)) == 0 &&
         a.vertices.size() == b.vertices.size() && a.normals.size() == b.normals.size() &&
         std::equal(a.vertices.data(), a.vertices.data() + a.vertices.size(), b.vertices.data()) &&
         std::equal(a.normals.data(), a.normals.data() + a.normals.size(), b.normals.data()) &&
         a.colour.size() == b.colour.size() &&
         std::memcmp(a.colour.data(), b.colour.data(), a.colour.size() * sizeof(Rgb8)) == 0;
}

/// Options of a volume for the generator's scene (depth range 3.5 m), and its frames fused at their true poses.
TsdfOptions syntheticSceneOptions() {
  TsdfOptions o;
  o.max_depth = 3.5f;
  return o;
}
void fuseSyntheticFrames(const synth::Generator& gen, TsdfVolume& volume) {
  for (std::size_t k = 0; k < gen.groundTruth().size(); ++k) {
    const RgbdFrame f = gen.render(int(k));
    volume.integrate(f.depth, f.colour, gen.sensor().camera, gen.groundTruth()[k].T_world_cam);
  }
}

}  // namespace

TEST(TsdfVolume, RaycastCrossingsAreZerosOfTheTrilinearField) {
  // The crossing refinement (one trilinear read and a Newton step on its gradient, a second step only after a
  // long one) against its definition: the interpolated distance at every returned vertex is ~0, as it is for the
  // bracketing search it short-cuts. Checked from the fused poses and from one between them (rays meet the
  // surface at other angles and cells).
  const FusedRoom room;
  const synth::Generator& gen = room.gen;
  const TsdfVolume& volume = room.volume;
  const std::vector<RgbdFrame>& frames = room.frames;
  const TsdfOptions& o = room.options;
  const PinholeCamera cam = gen.sensor().camera.scaled(0.5);
  for (const int k : {1, 3}) {
    Eigen::Isometry3d T = gen.groundTruth()[k].T_world_cam;
    for (const bool between : {false, true}) {
      if (between) T.translation() = 0.5 * (gen.groundTruth()[k].T_world_cam.translation() + gen.groundTruth()[k + 1].T_world_cam.translation());
      RaycastOptions ro;
      ro.colour = true;
      if (!between) ro.depth_hint = &frames[k].depth;
      const RaycastResult r = volume.raycast(cam, T, ro);
      const Eigen::Isometry3f Tf = T.cast<float>();
      std::vector<double> residual;
      for (std::size_t i = 0; i < r.depth.size(); ++i) {
        if (!(r.depth[i] > 0.0f)) continue;
        const auto d = volume.signedDistance(Tf * r.vertices[i]);
        if (d) residual.push_back(std::abs(*d));
      }
      ASSERT_GT(residual.size(), 10000u);
      std::sort(residual.begin(), residual.end());
      const double p50 = residual[residual.size() / 2], p99 = residual[residual.size() * 99 / 100];
      std::printf("frame %d%s: %zu crossings, |trilinear sdf| p50 %.2e m, p99 %.2e m\n", k, between ? "+" : "",
                  residual.size(), p50, p99);
      // The bracketing search alone: p50 ~0.7e-6 m, p99 ~0.5e-3 m (grazing rays and corners make the tail).
      EXPECT_LT(p50, 1e-5);
      EXPECT_LT(p99, 1e-3);
    }
  }
  // The Newton step's gradient against central differences, inside cells (the trilinear field's gradient jumps
  // across cell faces), wherever the band was observed.
  std::size_t checked = 0;
  for (int i = 0; i < 2000 && checked < 300; ++i) {
    const int u = 20 + (i * 37) % 600, v = 20 + (i * 53) % 440;
    const float d = frames[2].depth(u, v);
    if (!(d > 0.3f)) continue;
    const Eigen::Vector3f p_cam = gen.sensor().camera.backproject(u, v, d).cast<float>();
    // A point 1 cm in front of the surface, moved to the middle of its cell's x/y/z range.
    Eigen::Vector3f p = gen.groundTruth()[2].T_world_cam.cast<float>() * (p_cam * (1.0f - 0.01f / d));
    p = ((p / o.voxel_size).array().floor() + 0.37f).matrix() * o.voxel_size;
    Eigen::Vector3f gradient;
    if (!volume.signedDistance(p, &gradient)) continue;
    const float h = 1e-4f;
    Eigen::Vector3f numeric;
    bool inside = true;
    for (int a = 0; a < 3; ++a) {
      const auto plus = volume.signedDistance(p + Eigen::Vector3f::Unit(a) * h);
      const auto minus = volume.signedDistance(p - Eigen::Vector3f::Unit(a) * h);
      if (!plus || !minus) inside = false;
      else numeric[a] = (*plus - *minus) / (2.0f * h);
    }
    if (!inside) continue;
    EXPECT_LT((gradient - numeric).norm(), 1e-2f * std::max(1.0f, numeric.norm())) << gradient.transpose() << " vs " << numeric.transpose();
    ++checked;
  }
  EXPECT_GT(checked, 100u);
}

TEST(TsdfVolume, RaycastThroughTheDenseBlockGridEqualsTheHashedOneBitForBit) {
  synth::SynthOptions so;
  so.frames = 6;
  const synth::Generator gen(so);
  TsdfVolume volume(syntheticSceneOptions());
  fuseSyntheticFrames(gen, volume);
  const PinholeCamera cam = gen.sensor().camera;
  ASSERT_GT(volume.stats().active_blocks, 600u);  // more than one huge-page region of the pool
  const RgbdFrame f = gen.render(3);
  std::size_t hits = 0;
  const auto compare = [&](const char* what) {
    for (const double scale : {1.0, 0.5})
      for (const bool with_hint : {false, true}) {
        RaycastOptions dense;
        dense.colour = true;
        if (with_hint) dense.depth_hint = &f.depth;
        RaycastOptions hashed = dense;
        hashed.dense_block_lookup = false;
        const PinholeCamera c = cam.scaled(scale);
        const RaycastResult a = volume.raycast(c, gen.groundTruth()[3].T_world_cam, dense);
        const RaycastResult b = volume.raycast(c, gen.groundTruth()[3].T_world_cam, hashed);
        for (std::size_t i = 0; i < a.depth.size(); ++i) hits += a.depth[i] > 0.0f;
        EXPECT_TRUE(sameRaycast(a, b)) << what << ", scale " << scale << ", hint " << with_hint;
      }
  };
  compare("compact active region");
  EXPECT_GT(hits, 100000u);
  // A block far away makes the active region's bounding box too large for the grid: the ray cast falls back to
  // hashing and still agrees.
  volume.activateBlock(BlockCoord(4000, -4000, 4000));
  compare("scattered active region");
}

TEST(TsdfVolume, AHalfResolutionCastTakesEachRaysNearestValidHintOfItsTwoByTwoFootprint) {
  // A prediction at half the hint's resolution has its own footprint code (2x2 pixels, no branches): it must
  // start every ray where the general code does with the same footprints given as a hint at the rays'
  // resolution, each pixel the nearest valid depth of its 2x2 (0 where none is valid).
  synth::SynthOptions so;
  so.frames = 3;
  const synth::Generator gen(so);
  TsdfVolume volume(syntheticSceneOptions());
  fuseSyntheticFrames(gen, volume);
  const PinholeCamera cam = gen.sensor().camera;
  DepthImage hint = gen.render(1).depth;
  // Holes of every kind: single invalid pixels (zero, negative, NaN) and whole invalid footprints and tiles.
  std::size_t holes = 0;
  for (int v = 0; v < hint.height(); ++v)
    for (int u = 0; u < hint.width(); ++u) {
      float& d = hint(u, v);
      if ((u * 7 + v * 3) % 11 == 0) d = 0.0f;
      else if ((u + v * 5) % 13 == 0) d = -1.0f;
      else if ((u * 3 + v) % 17 == 0) d = std::numeric_limits<float>::quiet_NaN();
      else if (u / 16 == 9 && v / 16 == 7) d = 0.0f;  // a whole range tile of the half-resolution rays
      else if ((u / 2 + v / 2) % 29 == 0) d = 0.0f;    // whole footprints
      else continue;
      ++holes;
    }
  ASSERT_GT(holes, 40000u);
  const PinholeCamera half = cam.scaled(0.5);
  DepthImage pooled(half.width, half.height);
  std::size_t empty_footprints = 0;
  for (int v = 0; v < half.height; ++v)
    for (int u = 0; u < half.width; ++u) {
      float nearest = std::numeric_limits<float>::infinity();
      for (int y = 2 * v; y < 2 * v + 2; ++y)
        for (int x = 2 * u; x < 2 * u + 2; ++x)
          if (hint(x, y) > 0.0f) nearest = std::min(nearest, hint(x, y));
      pooled(u, v) = std::isfinite(nearest) ? nearest : 0.0f;
      empty_footprints += pooled(u, v) == 0.0f;
    }
  ASSERT_GT(empty_footprints, 500u);
  RaycastOptions full_hint;
  full_hint.colour = true;
  full_hint.depth_hint = &hint;
  RaycastOptions pooled_hint = full_hint;
  pooled_hint.depth_hint = &pooled;
  const RaycastResult a = volume.raycast(half, gen.groundTruth()[1].T_world_cam, full_hint);
  const RaycastResult b = volume.raycast(half, gen.groundTruth()[1].T_world_cam, pooled_hint);
  std::size_t hits = 0;
  for (std::size_t i = 0; i < a.depth.size(); ++i) hits += a.depth[i] > 0.0f;
  EXPECT_GT(hits, 30000u);
  EXPECT_TRUE(sameRaycast(a, b));
}

TEST(TsdfVolume, SwapOutAndInRoundTripsVoxelsBitForBit) {
  synth::SynthOptions so;
  so.frames = 2;
  const synth::Generator gen(so);
  TsdfOptions o;
  o.voxel_size = 0.02f;
  o.truncation = 0.06f;
  TsdfVolume volume(o);
  for (int k = 0; k < 2; ++k) {
    const RgbdFrame f = gen.render(k);
    volume.integrate(f.depth, f.colour, gen.sensor().camera, gen.groundTruth()[k].T_world_cam);
  }
  std::map<BlockCoord, VoxelBlock, BlockCoordLess> before;
  for (const BlockCoord& c : volume.blockCoords()) before[c] = *volume.readBlock(c);
  ASSERT_GT(before.size(), 100u);
  const TriangleMesh mesh_before = volume.extractMesh();
  volume.swapOutAll(BlockTier::Host);
  EXPECT_EQ(volume.stats().active_blocks, 0u);
  EXPECT_EQ(volume.tierOf(before.begin()->first), BlockTier::Host);
  volume.swapOutAll(BlockTier::Disk);
  EXPECT_EQ(volume.stats().host_blocks, 0u);
  EXPECT_EQ(volume.stats().disk_blocks, before.size());
  EXPECT_EQ(volume.tierOf(before.begin()->first), BlockTier::Disk);
  // The swap file seen in place (mapped) gives every swapped block, bit for bit, once each.
  {
    const TsdfVolume::SwappedBlocks swapped = volume.swappedBlocks();
    ASSERT_EQ(swapped.blocks.size(), before.size());
    std::set<BlockCoord, BlockCoordLess> seen;
    for (const auto& [coord, block] : swapped.blocks) {
      ASSERT_TRUE(before.count(coord));
      EXPECT_TRUE(seen.insert(coord).second);
      ASSERT_EQ(std::memcmp(block, &before.at(coord), sizeof(VoxelBlock)), 0);
    }
  }
  // Meshing reads the swapped-out blocks too.
  const TriangleMesh mesh_disk = volume.extractMesh();
  EXPECT_EQ(mesh_disk.vertices, mesh_before.vertices);
  EXPECT_EQ(canonical(mesh_disk.triangles), canonical(mesh_before.triangles));
  int k = 0;
  for (const auto& [coord, block] : before) {
    if (k++ % 2 == 0) {
      const VoxelBlock& back = volume.activateBlock(coord);  // swap in
      EXPECT_EQ(volume.tierOf(coord), BlockTier::Active);
      ASSERT_EQ(std::memcmp(&back, &block, sizeof(VoxelBlock)), 0);
    } else {
      const auto read = volume.readBlock(coord);  // read in place from disk
      ASSERT_TRUE(read);
      ASSERT_EQ(std::memcmp(&*read, &block, sizeof(VoxelBlock)), 0);
    }
  }
  EXPECT_EQ(volume.stats().blocks_read_from_disk, (before.size() + 1) / 2);
  // Half of them came back to RAM: the rest are still listed, with the bits they had.
  const TsdfVolume::SwappedBlocks rest = volume.swappedBlocks();
  EXPECT_EQ(rest.blocks.size(), before.size() / 2);
  for (const auto& [coord, block] : rest.blocks) ASSERT_EQ(std::memcmp(block, &before.at(coord), sizeof(VoxelBlock)), 0);
  EXPECT_TRUE(TsdfVolume(o).swappedBlocks().blocks.empty());  // no swap file at all
}

namespace {

/// A loop around the synthetic room: walls leave the view and come back.
synth::SynthOptions loopAroundTheRoom(int frames) {
  synth::SynthOptions so;
  so.trajectory = "loop";
  so.frames = frames;
  return so;
}

/// Coarse voxels and a short active window for loopAroundTheRoom(): blocks change tiers within a few frames, and a
/// frame's working set (max depth 2.6 m) stays well below a budget of about a MiB.
TsdfOptions coarseLoopVolume(int inactive_frames) {
  TsdfOptions o;
  o.voxel_size = 0.02f;
  o.truncation = 0.06f;
  o.inactive_frames = inactive_frames;
  o.max_depth = 2.6f;
  return o;
}

}  // namespace

TEST(TsdfVolume, MemoryBudgetSpillsToDiskAndGivesTheSameMap) {
  // A loop around the room: walls leave the view (and the active table), the budget pushes them to disk,
  // and the return to the start swaps them back in. The map must equal an unbounded volume's.
  const synth::SynthOptions so = loopAroundTheRoom(36);
  const synth::Generator gen(so);
  TsdfOptions o = coarseLoopVolume(3);  // a frame's working set well below the budget
  TsdfOptions bounded = o;
  bounded.memory_budget_mb = 1.6;
  TsdfVolume unbounded_volume(o), bounded_volume(bounded);
  for (int k = 0; k < so.frames; ++k) {
    const RgbdFrame f = gen.render(k);
    unbounded_volume.integrate(f.depth, f.colour, gen.sensor().camera, gen.groundTruth()[k].T_world_cam);
    bounded_volume.integrate(f.depth, f.colour, gen.sensor().camera, gen.groundTruth()[k].T_world_cam);
  }
  const TsdfStats a = unbounded_volume.stats(), b = bounded_volume.stats();
  std::printf("unbounded: %zu blocks, peak %.2f MiB; bounded: %zu active %zu host %zu disk, peak %.2f MiB, %zu written, %zu read\n",
              a.active_blocks + a.host_blocks, a.peak_ram_bytes / 1048576.0, b.active_blocks, b.host_blocks,
              b.disk_blocks, b.peak_ram_bytes / 1048576.0, b.blocks_written_to_disk, b.blocks_read_from_disk);
  EXPECT_EQ(a.disk_blocks, 0u);
  EXPECT_GT(b.blocks_written_to_disk, 0u);
  EXPECT_GT(b.blocks_read_from_disk, 0u);
  EXPECT_GT(a.peak_ram_bytes, b.peak_ram_bytes);  // single frames here touch up to ~1.5 MiB of blocks, which never spill
  EXPECT_LE(b.peak_ram_bytes, std::size_t(1.6 * 1048576 * 1.25));
  const TriangleMesh ma = unbounded_volume.extractMesh(), mb = bounded_volume.extractMesh();
  ASSERT_GT(ma.triangles.size(), 1000u);
  EXPECT_EQ(ma.vertices, mb.vertices);
  EXPECT_EQ(canonical(ma.triangles), canonical(mb.triangles));
}

namespace {

SurfaceError roomMeshError(const std::string& noise, int frames) {
  synth::SynthOptions so;
  so.frames = frames;
  so.noise = noise;
  so.seed = 5;
  const synth::Generator gen(so);
  TsdfOptions o;
  o.max_depth = 3.0f;  // keeps the volume small
  TsdfVolume volume(o);
  for (int k = 0; k < frames; ++k) {
    const RgbdFrame f = gen.render(k);
    volume.integrate(f.depth, f.colour, gen.sensor().camera, gen.groundTruth()[k].T_world_cam);
  }
  const TriangleMesh mesh = volume.extractMesh();
  EXPECT_GT(mesh.triangles.size(), 10000u);
  return meshErrorAgainstScene(mesh, gen, {0, frames / 2, frames - 1});
}

}  // namespace

TEST(TsdfVolume, NoiselessRoomMeshIsWithinThreeMillimetres) {
  const SurfaceError e = roomMeshError("none", 8);
  std::printf("noiseless room mesh: mean distance %.5f m, %.3f of vertices verified\n", e.mean, e.verified_fraction);
  EXPECT_LT(e.mean, 0.003);
  EXPECT_GT(e.verified_fraction, 0.8);
}

TEST(TsdfVolume, KinectNoiseRoomMeshIsWithinSixMillimetres) {
  const SurfaceError e = roomMeshError("kinect", 12);
  std::printf("kinect-noise room mesh: mean distance %.5f m, %.3f of vertices verified\n", e.mean, e.verified_fraction);
  EXPECT_LT(e.mean, 0.006);
  EXPECT_GT(e.verified_fraction, 0.8);
}

namespace {

/// A mesh as a sorted list of triangles, each its three (position, colour) corners rotated to start at the
/// smallest: independent of vertex numbering and of triangle order.
std::vector<std::array<std::array<float, 6>, 3>> trianglesByCorners(const TriangleMesh& m) {
  std::vector<std::array<std::array<float, 6>, 3>> out;
  for (const auto& t : m.triangles) {
    std::array<std::array<float, 6>, 3> c;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f& p = m.vertices[t[k]];
      const Rgb8 col = m.colours[t[k]];
      c[k] = {p.x(), p.y(), p.z(), float(col.r), float(col.g), float(col.b)};
    }
    std::rotate(c.begin(), std::min_element(c.begin(), c.end()), c.end());
    out.push_back(c);
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

TEST(TsdfVolume, MeshWrittenBlockByBlockEqualsTheExtractedMesh) {
  // Blocks in every tier (a small budget sends some to disk), coordinates on both sides of zero.
  const synth::SynthOptions so = loopAroundTheRoom(12);
  const synth::Generator gen(so);
  TsdfOptions o = coarseLoopVolume(2);
  o.memory_budget_mb = 1.0;
  TsdfVolume volume(o);
  for (int k = 0; k < so.frames; ++k) {
    const RgbdFrame f = gen.render(k);
    volume.integrate(f.depth, f.colour, gen.sensor().camera, gen.groundTruth()[k].T_world_cam);
  }
  const TsdfStats stats = volume.stats();
  EXPECT_GT(stats.disk_blocks, 0u);
  EXPECT_GT(stats.host_blocks + stats.active_blocks, 0u);
  const TriangleMesh mesh = volume.extractMesh();
  ASSERT_GT(mesh.triangles.size(), 1000u);
  bool negative = false, positive = false;
  for (const BlockCoord& c : volume.blockCoords()) negative |= c.z() < 0, positive |= c.z() > 0;
  EXPECT_TRUE(negative && positive);
  const std::string path = ::testing::TempDir() + "/streamed_mesh.ply";
  const auto [vertices, triangles] = volume.writeMeshPly(path);
  EXPECT_EQ(vertices, mesh.vertices.size());
  EXPECT_EQ(triangles, mesh.triangles.size());
  const TriangleMesh back = readPlyMesh(path);
  ASSERT_EQ(back.vertices.size(), mesh.vertices.size());
  ASSERT_EQ(back.colours.size(), mesh.colours.size());
  EXPECT_EQ(trianglesByCorners(back), trianglesByCorners(mesh));
  // writePly of the in-memory mesh (streamed too) reads back as the same mesh.
  const std::string whole = ::testing::TempDir() + "/whole_mesh.ply";
  writePly(whole, mesh);
  const TriangleMesh again = readPlyMesh(whole);
  EXPECT_EQ(again.vertices, mesh.vertices);
  EXPECT_EQ(again.triangles, mesh.triangles);
  std::remove(path.c_str());
  std::remove(whole.c_str());
  EXPECT_THROW(volume.writeMeshPly("/nonexistent_dir_rgbdslam/mesh.ply"), Error);
}

TEST(TsdfVolume, PlyMeshWriterRejectsBadIndicesAndLeavesNoFile) {
  const std::string path = ::testing::TempDir() + "/bad_mesh.ply";
  {
    PlyMeshWriter writer(path);
    writer.addVertex({0, 0, 0}, {1, 2, 3});
    writer.addVertex({1, 0, 0}, {1, 2, 3});
    EXPECT_THROW(writer.addTriangle(0, 1, 2), Error);  // vertex 2 does not exist
  }
  FILE* f = std::fopen(path.c_str(), "rb");
  EXPECT_EQ(f, nullptr);  // never finished: nothing at the path
  if (f) std::fclose(f);
}

TEST(TsdfVolume, BudgetWithoutActiveSpillingNeverChangesTheRaycast) {
  // spill_active false (the pipeline's default): only blocks that left the active table go to disk, so every
  // ray cast equals the unbounded volume's, frame by frame, while blocks are written to disk and read back.
  const synth::SynthOptions so = loopAroundTheRoom(24);
  const synth::Generator gen(so);
  TsdfOptions o = coarseLoopVolume(3);
  TsdfOptions bounded = o;
  bounded.memory_budget_mb = 1.0;
  bounded.spill_active = false;
  TsdfVolume unbounded_volume(o), bounded_volume(bounded);
  const PinholeCamera camera = gen.sensor().camera;
  for (int k = 0; k < so.frames; ++k) {
    const RgbdFrame f = gen.render(k);
    const Eigen::Isometry3d& T = gen.groundTruth()[k].T_world_cam;
    unbounded_volume.integrate(f.depth, f.colour, camera, T);
    bounded_volume.integrate(f.depth, f.colour, camera, T);
    const RaycastResult a = unbounded_volume.raycast(camera, T, RaycastOptions{}),
                        b = bounded_volume.raycast(camera, T, RaycastOptions{});
    ASSERT_EQ(std::memcmp(a.depth.data(), b.depth.data(), a.depth.size() * sizeof(float)), 0) << "frame " << k;
  }
  const TsdfStats s = bounded_volume.stats();
  EXPECT_GT(s.blocks_written_to_disk, 0u);
  EXPECT_GT(s.disk_blocks, 0u);
  EXPECT_LT(s.ram_bytes, unbounded_volume.stats().ram_bytes);
  const TriangleMesh ma = unbounded_volume.extractMesh(), mb = bounded_volume.extractMesh();
  EXPECT_EQ(ma.vertices, mb.vertices);
  EXPECT_EQ(canonical(ma.triangles), canonical(mb.triangles));
}

namespace {

/// Every block of every tier, by coordinate.
std::map<BlockCoord, VoxelBlock, BlockCoordLess> allBlocks(const TsdfVolume& v) {
  std::map<BlockCoord, VoxelBlock, BlockCoordLess> out;
  for (const BlockCoord& c : v.blockCoords()) out[c] = *v.readBlock(c);
  return out;
}

void expectSameBlocks(const TsdfVolume& got, const TsdfVolume& want, const char* what) {
  const auto a = allBlocks(got), b = allBlocks(want);
  ASSERT_EQ(a.size(), b.size()) << what;
  for (auto i = a.begin(), j = b.begin(); i != a.end(); ++i, ++j) {
    ASSERT_TRUE(i->first == j->first) << what;
    ASSERT_EQ(std::memcmp(&i->second, &j->second, sizeof(VoxelBlock)), 0)
        << what << ": block " << i->first.transpose();
  }
}

}  // namespace

TEST(TsdfVolume, TwinIntegrationEndsAsIfTheTwinIntegratedAlone) {
  // The world volume takes every frame; its twin (a sub-map) starts at frame 8 with content of its own (frame 3,
  // which the world volume never saw) and a budget that spills its blocks to disk. Each must end bit-identical to
  // the same volume integrating its frames alone, on every SIMD path.
  const synth::SynthOptions so = loopAroundTheRoom(30);
  const synth::Generator gen(so);
  const TsdfOptions o = coarseLoopVolume(3);
  TsdfOptions sub = o;
  sub.memory_budget_mb = 1.6;
  std::vector<simd::Path> paths = {simd::Path::Scalar, simd::Path::Auto};
  std::size_t twin_written = 0;
  for (const simd::Path p : paths) {
    simd::setPath(p);
    TsdfVolume world(o), twin(sub), world_alone(o), twin_alone(sub);
    const RgbdFrame prior = gen.render(3);
    twin.integrate(prior.depth, prior.colour, gen.sensor().camera, gen.groundTruth()[3].T_world_cam);
    twin_alone.integrate(prior.depth, prior.colour, gen.sensor().camera, gen.groundTruth()[3].T_world_cam);
    for (int k = 0; k < so.frames; ++k) {
      if (k == 3) continue;
      const RgbdFrame f = gen.render(k);
      const Eigen::Isometry3d& T = gen.groundTruth()[k].T_world_cam;
      world.integrate(f.depth, f.colour, gen.sensor().camera, T, k >= 8 ? &twin : nullptr);
      world_alone.integrate(f.depth, f.colour, gen.sensor().camera, T);
      if (k >= 8) twin_alone.integrate(f.depth, f.colour, gen.sensor().camera, T);
    }
    EXPECT_EQ(twin.integratedFrames(), twin_alone.integratedFrames());
    EXPECT_EQ(twin.stats().last_frame_blocks, twin_alone.stats().last_frame_blocks);
    expectSameBlocks(world, world_alone, "world");
    expectSameBlocks(twin, twin_alone, "twin");
    twin_written = twin.stats().blocks_written_to_disk;
    EXPECT_EQ(twin_written, twin_alone.stats().blocks_written_to_disk);
  }
  simd::setPath(simd::Path::Auto);
  EXPECT_GT(twin_written, 0u);  // the twin's own budget was exercised
  // A twin on another grid, or the volume itself, is refused.
  TsdfOptions other = o;
  other.voxel_size = 0.03f;
  TsdfVolume a(o), b(other);
  const RgbdFrame f = gen.render(0);
  EXPECT_THROW(a.integrate(f.depth, f.colour, gen.sensor().camera, Eigen::Isometry3d::Identity(), &b), Error);
  EXPECT_THROW(a.integrate(f.depth, f.colour, gen.sensor().camera, Eigen::Isometry3d::Identity(), &a), Error);
  EXPECT_EQ(b.integratedFrames(), 0);
}

TEST(TsdfVolume, VolumesReuseCachedVoxelRegionsAndStartFromFreshVoxels) {
  synth::SynthOptions so;
  so.frames = 3;
  const synth::Generator gen(so);
  const PinholeCamera cam = gen.sensor().camera;
  TsdfOptions o;
  o.max_depth = 3.5f;
  const auto build = [&](TsdfVolume& volume, int frames) {
    for (int k = 0; k < frames; ++k) {
      const RgbdFrame f = gen.render(k);
      volume.integrate(f.depth, f.colour, cam, gen.groundTruth()[k].T_world_cam);
    }
  };
  RaycastOptions ro;
  ro.colour = true;
  const Eigen::Isometry3d T_view = gen.groundTruth()[1].T_world_cam;
  releaseVoxelMemory();
  // Without a prefault nothing is cached: a freed volume's regions leave the process.
  { TsdfVolume unused(o); build(unused, 1); }
  EXPECT_EQ(cachedVoxelMemoryBytes(), 0u);

  const std::size_t cached = std::size_t(16) << 20;
  prefaultVoxelMemory(cached);
  EXPECT_EQ(cachedVoxelMemoryBytes(), cached);
  RaycastResult first;
  {
    // A volume that writes other voxels into the regions, then frees them.
    TsdfVolume other(o);
    build(other, 3);
    EXPECT_LT(cachedVoxelMemoryBytes(), cached);  // it took its regions from the cache
    first = other.raycast(cam, T_view, ro);
  }
  EXPECT_EQ(cachedVoxelMemoryBytes(), cached);  // back in the cache, none unmapped, none added
  {
    // The next volume gets those regions again, with their old voxels: it must start from fresh ones, so it
    // ends bit-identical to a volume on memory nobody used.
    TsdfVolume reused(o);
    build(reused, 3);
    EXPECT_LT(cachedVoxelMemoryBytes(), cached);
    EXPECT_TRUE(sameRaycast(reused.raycast(cam, T_view, ro), first));
    TsdfVolume partial(o);  // and one frame only: no voxel of the other frames may show through
    build(partial, 1);
    releaseVoxelMemory();
    EXPECT_EQ(cachedVoxelMemoryBytes(), 0u);
    TsdfVolume fresh(o);
    build(fresh, 1);
    EXPECT_TRUE(sameRaycast(partial.raycast(cam, T_view, ro), fresh.raycast(cam, T_view, ro)));
  }
  EXPECT_EQ(cachedVoxelMemoryBytes(), 0u);  // after the release, freed regions are unmapped again
}
