// The TSDF sub-map model (seed 002 Sect. III-1): a sub-map's mesh mapped to the world lies on the true surface, two
// sub-maps built in their own frames agree with one volume built in the world frame, a closed (swapped-out) sub-map
// gives the identical mesh from disk and keeps almost nothing in RAM, and the back-end wires it all together.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numeric>

#include "rgbdslam/backend/slam_backend.h"
#include "rgbdslam/backend/submap.h"
#include "rgbdslam/backend/tsdf_submap_model.h"
#include "rgbdslam/core/error.h"
#include "rgbdslam/core/se3.h"
#include "scene_fixture.h"

using namespace rgbdslam;

namespace {

Eigen::Isometry3d pose(const Eigen::Vector3d& t, const Eigen::Vector3d& rotation_vector) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = so3::exp(rotation_vector);
  T.translation() = t;
  return T;
}

/// Unsigned distance (m) from p (world) to the box room plus its cube.
double surfaceDistance(const Eigen::Vector3d& p) {
  double d = std::numeric_limits<double>::infinity();
  for (const auto& plane : test::boxRoom()) d = std::min(d, std::abs(plane.n.dot(p) - plane.d));
  const Eigen::Vector3d q = (p - test::kCubeCentre).cwiseAbs() - Eigen::Vector3d::Constant(test::kCubeHalf);
  const double box = q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
  return std::min(d, std::abs(box));
}

/// A short hand-held path in the room: frame k at T_world_cam(k).
Eigen::Isometry3d cameraPose(int k) {
  return pose({0.02 * k, -0.01 * k, 0.015 * k}, {0.01 * k, -0.02 * k, 0.005 * k});
}

RgbdFrame renderFrame(int k) {
  RgbdFrame f;
  f.index = k;
  f.timestamp = k / 30.0;
  f.depth = test::renderPlanes(test::testCamera(), cameraPose(k), test::boxRoom(), test::kCubeCentre, test::kCubeHalf);
  // Colour from the depth, so that the colour path is exercised and deterministic.
  f.colour = ColourImage(f.depth.width(), f.depth.height());
  for (int v = 0; v < f.depth.height(); ++v)
    for (int u = 0; u < f.depth.width(); ++u) {
      const auto g = std::uint8_t(std::clamp(f.depth(u, v) * 60.0f, 0.0f, 255.0f));
      f.colour(u, v) = {g, std::uint8_t(255 - g), 100};
    }
  return f;
}

TsdfSubmapOptions modelOptions() {
  TsdfSubmapOptions o;
  o.volume.voxel_size = 0.02f;  // coarse: fast, and the tolerances below are stated in voxels
  o.volume.truncation = 0.08f;
  return o;
}

/// A sub-map whose origin is frame `first`'s camera, fused with frames [first, last) at their exact poses.
std::unique_ptr<TsdfSubmapModel> buildSubmap(int first, int last, Eigen::Isometry3d& T_world_submap) {
  T_world_submap = cameraPose(first);
  auto model = std::make_unique<TsdfSubmapModel>(test::testCamera(), modelOptions());
  for (int k = first; k < last; ++k) model->integrate(renderFrame(k), T_world_submap.inverse() * cameraPose(k));
  return model;
}

struct Distances {
  double mean = 0, p99 = 0;
  std::size_t n = 0;
};

Distances summarise(std::vector<double> e) {
  Distances d;
  d.n = e.size();
  if (e.empty()) return d;
  d.mean = std::accumulate(e.begin(), e.end(), 0.0) / double(e.size());
  const auto k = e.begin() + std::ptrdiff_t(0.99 * double(e.size() - 1));
  std::nth_element(e.begin(), k, e.end());
  d.p99 = *k;
  return d;
}

Distances toTrueSurface(const std::vector<Eigen::Vector3f>& points) {
  std::vector<double> e;
  for (const auto& p : points) e.push_back(surfaceDistance(p.cast<double>()));
  return summarise(std::move(e));
}

/// The smallest |TSDF| (m) over the volumes (each at T_volume_world) at each point, where any defines it; the
/// fraction of points where one does.
Distances toVolumes(const std::vector<std::pair<const TsdfVolume*, Eigen::Isometry3d>>& volumes,
                    const std::vector<Eigen::Vector3f>& points, double& defined_fraction) {
  std::vector<double> e;
  for (const auto& p : points) {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& [volume, T_volume_world] : volumes)
      if (const auto sd = volume->signedDistance((T_volume_world * p.cast<double>()).cast<float>()))
        best = std::min(best, double(std::abs(*sd)));
    if (std::isfinite(best)) e.push_back(best);
  }
  defined_fraction = points.empty() ? 0.0 : double(e.size()) / double(points.size());
  return summarise(std::move(e));
}

}  // namespace

TEST(TsdfSubmap, MeshMappedToTheWorldLiesOnTheTrueSurface) {
  Eigen::Isometry3d T_world_submap;
  const auto model = buildSubmap(3, 9, T_world_submap);  // an origin away from the world's
  ASSERT_GT(T_world_submap.translation().norm(), 0.05);
  TriangleMesh mesh;
  ASSERT_TRUE(model->appendMesh(T_world_submap, mesh));
  ASSERT_GT(mesh.triangles.size(), 5000u);
  ASSERT_EQ(mesh.colours.size(), mesh.vertices.size());
  const Distances d = toTrueSurface(mesh.vertices);
  std::printf("sub-map mesh in the world: %zu vertices, distance to the true surface mean %.2f mm, p99 %.2f mm\n",
              d.n, d.mean * 1e3, d.p99 * 1e3);
  // Exact depth: marching cubes on a 2 cm grid recovers the planes to a fraction of a voxel; the rest are the
  // usual TSDF artefacts along the cube's silhouette (projective distances behind an occluding edge).
  EXPECT_LT(d.mean, 0.002) << "mean distance " << d.mean;
  EXPECT_LT(d.p99, 0.01) << "99th percentile " << d.p99;
  // The same mesh left in the sub-map frame is not on the surface: the test can tell a wrong pose.
  TriangleMesh local;
  model->appendMesh(Eigen::Isometry3d::Identity(), local);
  EXPECT_GT(toTrueSurface(local.vertices).mean, 0.01);

  // The cloud is the mesh's vertices, with colours and unit normals, in the same frame.
  PointCloud cloud;
  model->appendCloud(T_world_submap, cloud);
  ASSERT_EQ(cloud.points.size(), mesh.vertices.size());
  ASSERT_EQ(cloud.colours.size(), cloud.points.size());
  ASSERT_EQ(cloud.normals.size(), cloud.points.size());
  for (std::size_t i = 0; i < cloud.points.size(); i += 97) {
    EXPECT_LT((cloud.points[i] - mesh.vertices[i]).norm(), 1e-5f);
    EXPECT_NEAR(cloud.normals[i].norm(), 1.0f, 1e-4f);
  }
}

TEST(TsdfSubmap, ASubmapOnTheWorldGridIsTheWorldVolumesTwinAndMapsToTheWorld) {
  // Issue 17: a sub-map laid on the world grid (volume pose T_world_submap^-1) holds exactly what a world-frame
  // volume fused from the same frames holds, whether it integrates them itself or as the world volume's twin, and
  // its mesh and cloud still come out at the sub-map's pose.
  const Eigen::Isometry3d T_world_submap = cameraPose(3);
  TsdfSubmapModel own(test::testCamera(), modelOptions()), twin(test::testCamera(), modelOptions());
  own.setVolumePose(T_world_submap.inverse());
  twin.setVolumePose(T_world_submap.inverse());
  TsdfVolume world(modelOptions().volume), reference(modelOptions().volume);
  for (int k = 0; k < 9; ++k) {
    const RgbdFrame f = renderFrame(k);
    const PinholeCamera camera = test::testCamera().ideal();
    world.integrate(f.depth, f.colour, camera, cameraPose(k), k >= 3 ? &twin.openVolume() : nullptr);
    if (k < 3) continue;
    own.integrate(f, T_world_submap.inverse() * cameraPose(k));
    reference.integrate(f.depth, f.colour, camera, cameraPose(k));
  }
  const TriangleMesh want = reference.extractMesh();
  ASSERT_GT(want.triangles.size(), 5000u);
  for (const TsdfSubmapModel* m : {&own, &twin}) {
    // Laid on the world grid, the sub-map's voxels are the reference's (the pose round trip aside: own's).
    const TriangleMesh local = m->volume().extractMesh();
    ASSERT_EQ(local.vertices.size(), want.vertices.size());
    double worst = 0;
    for (std::size_t i = 0; i < want.vertices.size(); ++i)
      worst = std::max(worst, double((local.vertices[i] - want.vertices[i]).norm()));
    EXPECT_LT(worst, 1e-5) << (m == &own ? "own" : "twin");
    // appendMesh maps by T_world_submap * volume pose: the world mesh, on the true surface.
    TriangleMesh mesh;
    ASSERT_TRUE(m->appendMesh(T_world_submap, mesh));
    ASSERT_EQ(mesh.vertices.size(), want.vertices.size());
    for (std::size_t i = 0; i < mesh.vertices.size(); i += 97) EXPECT_LT((mesh.vertices[i] - want.vertices[i]).norm(), 1e-4f);
    EXPECT_LT(toTrueSurface(mesh.vertices).mean, 0.002);
    PointCloud cloud;
    m->appendCloud(T_world_submap, cloud);
    ASSERT_EQ(cloud.points.size(), want.vertices.size());
    EXPECT_LT(toTrueSurface(cloud.points).mean, 0.002);
  }
  EXPECT_TRUE(twin.volume().integratedFrames() == 6);
  // The twin's voxels are the reference's bit for bit (same grid, same poses, same frames).
  for (const BlockCoord& c : reference.blockCoords()) {
    const auto a = reference.readBlock(c), b = twin.volume().readBlock(c);
    ASSERT_TRUE(a && b);
    ASSERT_EQ(std::memcmp(&*a, &*b, sizeof(VoxelBlock)), 0);
  }
  // The grid is chosen before anything is fused.
  EXPECT_THROW(own.setVolumePose(Eigen::Isometry3d::Identity()), Error);
}

// The map's fusion at the end (fuseVolumeInto): a sub-map whose grid coincides with the target's -- on the world
// grid and not moved by the graph, or moved by whole voxels -- is copied voxel for voxel. Before, every sample
// needed all 8 trilinear corners observed, those of zero weight included, so the band's outer voxels were lost
// (the fused mesh of tum_fr1_rpy_100 had 16 % fewer vertices than the tracker's volume over the same frames).
TEST(TsdfSubmap, ASubmapOnTheTargetGridIsCopiedVoxelForVoxel) {
  const auto floorDiv = [](int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); };
  TsdfVolume sub(modelOptions().volume);
  for (int k = 0; k < 4; ++k) {
    const RgbdFrame f = renderFrame(k);
    sub.integrate(f.depth, f.colour, test::testCamera().ideal(), cameraPose(k));
  }
  const std::vector<BlockCoord> coords = sub.blockCoords();
  ASSERT_GT(coords.size(), 100u);
  for (const Eigen::Vector3i shift : {Eigen::Vector3i(0, 0, 0), Eigen::Vector3i(3, -2, 1)}) {
    TsdfVolume global(modelOptions().volume);
    const float vs = modelOptions().volume.voxel_size;
    const Eigen::Isometry3d T_global_sub(Eigen::Translation3d(shift.cast<double>() * vs));
    fuseVolumeInto(sub, T_global_sub, global);
    std::size_t observed = 0, copied = 0;
    for (const BlockCoord& c : coords) {
      const auto block = sub.readBlock(c);
      ASSERT_TRUE(block);
      for (int z = 0; z < kBlockSide; ++z)
        for (int y = 0; y < kBlockSide; ++y)
          for (int x = 0; x < kBlockSide; ++x) {
            const Voxel& v = block->voxels[VoxelBlock::index(x, y, z)];
            if (v.weight == 0) continue;
            ++observed;
            const Eigen::Vector3i g = c * kBlockSide + Eigen::Vector3i(x, y, z) + shift;
            const BlockCoord gc(floorDiv(g.x(), kBlockSide), floorDiv(g.y(), kBlockSide), floorDiv(g.z(), kBlockSide));
            const auto target = global.readBlock(gc);
            if (!target) continue;
            const Eigen::Vector3i l = g - gc * kBlockSide;
            const Voxel& t = target->voxels[VoxelBlock::index(l.x(), l.y(), l.z())];
            copied += t.weight == v.weight && t.tsdf == v.tsdf && t.colour.r == v.colour.r &&
                      t.colour.g == v.colour.g && t.colour.b == v.colour.b;
          }
    }
    EXPECT_EQ(copied, observed) << "shift " << shift.transpose();
    EXPECT_EQ(sub.extractMesh().vertices.size(), global.extractMesh().vertices.size()) << "shift " << shift.transpose();
  }
}

TEST(TsdfSubmap, TwoSubmapsInTheirOwnFramesAgreeWithOneWorldVolume) {
  Eigen::Isometry3d T_world_a, T_world_b;
  const auto a = buildSubmap(0, 6, T_world_a);
  const auto b = buildSubmap(6, 12, T_world_b);
  TsdfVolume world(modelOptions().volume);
  for (int k = 0; k < 12; ++k) {
    const RgbdFrame f = renderFrame(k);
    world.integrate(f.depth, f.colour, test::testCamera(), cameraPose(k));
  }
  TriangleMesh both;
  a->appendMesh(T_world_a, both);
  const std::size_t a_vertices = both.vertices.size();
  b->appendMesh(T_world_b, both);
  ASSERT_GT(a_vertices, 1000u);
  ASSERT_GT(both.vertices.size(), a_vertices + 1000);
  for (const auto& t : both.triangles)
    for (int k : t) ASSERT_LT(std::size_t(k), both.vertices.size());
  // The sub-maps' surface in the world volume's TSDF, and the world mesh in the sub-maps' TSDFs.
  double defined = 0;
  const Distances in_world = toVolumes({{&world, Eigen::Isometry3d::Identity()}}, both.vertices, defined);
  EXPECT_GT(defined, 0.98);
  EXPECT_LT(in_world.mean, 0.002) << in_world.mean;
  EXPECT_LT(in_world.p99, 0.01) << in_world.p99;
  const TriangleMesh world_mesh = world.extractMesh();
  const Distances in_submaps =
      toVolumes({{&a->volume(), T_world_a.inverse()}, {&b->volume(), T_world_b.inverse()}}, world_mesh.vertices,
                defined);
  EXPECT_GT(defined, 0.98);
  EXPECT_LT(in_submaps.mean, 0.002) << in_submaps.mean;
  EXPECT_LT(in_submaps.p99, 0.01) << in_submaps.p99;
  // Sub-map b mapped by a pose 3 cm off does not agree: the comparison can fail.
  TriangleMesh shifted;
  b->appendMesh(Eigen::Translation3d(0.03, 0.0, 0.0) * T_world_b, shifted);
  const Distances off = toVolumes({{&world, Eigen::Isometry3d::Identity()}}, shifted.vertices, defined);
  EXPECT_GT(off.mean, 0.005) << off.mean;
  std::printf("sub-maps vs world volume: |TSDF| mean %.2f / %.2f mm (p99 %.2f / %.2f mm); 3 cm off: %.2f mm\n",
              in_world.mean * 1e3, in_submaps.mean * 1e3, in_world.p99 * 1e3, in_submaps.p99 * 1e3, off.mean * 1e3);
}

TEST(TsdfSubmap, MeshCloudExtractedBySlabsIsTheDownsampledVertexCloud) {
  // The back-end's map cloud (BackendResult::cloud) is extracted slab by slab: the same cells as voxelDownsample
  // of the whole mesh's vertex cloud, with the same means, colours and normals (the sums only in another order),
  // from blocks in RAM and then from the swap file.
  Eigen::Isometry3d T_world_submap;
  const auto model = buildSubmap(0, 12, T_world_submap);
  for (const double cell : {0.015, 0.02, 0.05}) {
    const PointCloud reference = voxelDownsample(model->volume().extractPointCloud(), cell);
    const PointCloud streamed = model->volume().extractMeshCloud(cell);
    ASSERT_GT(reference.points.size(), 1000u);
    ASSERT_EQ(streamed.points.size(), reference.points.size()) << cell;
    ASSERT_EQ(streamed.colours.size(), streamed.points.size());
    ASSERT_EQ(streamed.normals.size(), streamed.points.size());
    const auto byPosition = [](const PointCloud& c) {
      std::vector<std::size_t> order(c.points.size());
      std::iota(order.begin(), order.end(), std::size_t(0));
      std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
        const Eigen::Vector3f &p = c.points[a], &q = c.points[b];
        return std::make_tuple(p.z(), p.y(), p.x()) < std::make_tuple(q.z(), q.y(), q.x());
      });
      return order;
    };
    const auto ra = byPosition(reference), sa = byPosition(streamed);
    std::size_t moved = 0, recoloured = 0, turned = 0;
    for (std::size_t k = 0; k < ra.size(); ++k) {
      const std::size_t i = ra[k], j = sa[k];
      moved += (reference.points[i] - streamed.points[j]).norm() > 1e-6f;
      recoloured += !(reference.colours[i] == streamed.colours[j]);
      turned += (reference.normals[i] - streamed.normals[j]).norm() > 1e-4f;
    }
    EXPECT_EQ(moved, 0u) << cell;
    EXPECT_EQ(recoloured, 0u) << cell;
    EXPECT_EQ(turned, 0u) << cell;
  }
  model->onClosed();  // every block on disk: the same cloud read from the swap file
  EXPECT_EQ(model->volume().extractMeshCloud(0.02).points.size(),
            voxelDownsample(model->volume().extractPointCloud(), 0.02).points.size());
  EXPECT_THROW(model->volume().extractMeshCloud(0.0), Error);
  EXPECT_THROW(model->volume().extractMeshCloud(-1.0), Error);
}

TEST(TsdfSubmap, ClosedSubmapIsOnDiskAndGivesTheIdenticalMesh) {
  Eigen::Isometry3d T_world_submap;
  const auto model = buildSubmap(0, 8, T_world_submap);
  const std::size_t blocks = model->volume().blockCoords().size();
  const std::size_t ram_open = model->memoryBytes();
  TriangleMesh before, after;
  PointCloud cloud_before, cloud_after;
  model->appendMesh(T_world_submap, before);
  model->appendCloud(T_world_submap, cloud_before);
  model->onClosed();
  EXPECT_TRUE(model->closed());
  const TsdfStats s = model->volume().stats();
  EXPECT_EQ(s.disk_blocks, blocks);
  EXPECT_EQ(s.active_blocks + s.host_blocks, 0u);
  // Only the disk tier's index (coordinate -> record, a few bytes per block) stays in RAM: 4 KiB blocks left.
  EXPECT_LT(model->memoryBytes(), ram_open / 50) << model->memoryBytes() << " of " << ram_open;
  EXPECT_LT(model->memoryBytes(), blocks * 64 + 3 * 65536);
  std::printf("closed sub-map: %zu blocks, RAM %.1f KiB open -> %.1f KiB closed\n", blocks, ram_open / 1024.0,
              model->memoryBytes() / 1024.0);
  model->appendMesh(T_world_submap, after);
  model->appendCloud(T_world_submap, cloud_after);
  EXPECT_EQ(after.vertices, before.vertices);
  EXPECT_EQ(after.triangles, before.triangles);
  EXPECT_EQ(after.colours, before.colours);
  EXPECT_EQ(cloud_after.points, cloud_before.points);
  EXPECT_EQ(cloud_after.normals, cloud_before.normals);
  // The mesh the cloud's extraction kept for the next appendMesh is the same mesh.
  TriangleMesh cached;
  model->appendMesh(T_world_submap, cached);
  EXPECT_EQ(cached.vertices, before.vertices);
  EXPECT_EQ(cached.triangles, before.triangles);
  // Meshing read the blocks from the swap file without bringing them back into RAM.
  EXPECT_EQ(model->volume().stats().disk_blocks, blocks);
  EXPECT_LT(model->memoryBytes(), ram_open / 50);
  EXPECT_THROW(model->integrate(renderFrame(0), Eigen::Isometry3d::Identity()), Error);
}

TEST(TsdfSubmap, RejectsAFrameOfAnotherSizeAndBadOptions) {
  TsdfSubmapModel model(test::testCamera(), modelOptions());
  RgbdFrame f;
  f.depth = DepthImage(64, 48, 1.0f);
  EXPECT_THROW(model.integrate(f, Eigen::Isometry3d::Identity()), Error);
  TsdfSubmapOptions bad = modelOptions();
  bad.volume.truncation = 0.001f;  // below one voxel
  EXPECT_THROW(tsdfModelFactory(bad), Error);
  EXPECT_EQ(parseSubmapModelKind("tsdf"), SubmapModelKind::Tsdf);
  EXPECT_EQ(parseSubmapModelKind(toString(SubmapModelKind::PointCloud)), SubmapModelKind::PointCloud);
  EXPECT_THROW(parseSubmapModelKind("voxels"), Error);
}

TEST(TsdfSubmap, ThreadedFusionGivesTheSyncSubmaps) {
  // In threaded mode the frames are fused into the open sub-map on the back-end's fusion thread (issue 13); each
  // sub-map is closed only once its last frame is fused, so the sub-maps -- and the map made of them -- are the
  // synchronous run's. queue_capacity 1: the frame thread waits on the fusion thread as often as it can.
  auto run = [&](bool sync) {
    BackendOptions o;
    o.sync = sync;
    o.queue_capacity = 1;
    o.submap_translation = 0.1;
    SlamBackend backend(o, test::testCamera(), tsdfModelFactory(modelOptions()));
    for (int k = 0; k < 20; ++k) backend.addFrame(renderFrame(k), cameraPose(k));
    return backend.finish();
  };
  const BackendResult sync = run(true), threaded = run(false);
  ASSERT_GE(sync.submaps, 3u);
  EXPECT_EQ(threaded.submaps, sync.submaps);
  EXPECT_EQ(threaded.report.at("timing").at("fusion").at("count"), sync.report.at("timing").at("fusion").at("count"));
  const TriangleMesh a = sync.mapMesh(), b = threaded.mapMesh();
  ASSERT_GT(a.vertices.size(), 1000u);
  EXPECT_EQ(a.vertices.size(), b.vertices.size());
  EXPECT_EQ(a.triangles.size(), b.triangles.size());
  ASSERT_EQ(threaded.trajectory.size(), sync.trajectory.size());
  for (std::size_t i = 0; i < sync.trajectory.size(); ++i)
    EXPECT_TRUE(threaded.trajectory[i].T_world_cam.isApprox(sync.trajectory[i].T_world_cam, 1e-9)) << i;
}

TEST(TsdfSubmap, BackendBuildsTheMeshFromClosedSubmapsAtTheirPoses) {
  BackendOptions o;
  o.sync = true;
  o.submap_translation = 0.1;  // the 20-frame path moves ~0.5 m: several sub-maps
  SlamBackend backend(o, test::testCamera(), tsdfModelFactory(modelOptions()));
  for (int k = 0; k < 20; ++k) backend.addFrame(renderFrame(k), cameraPose(k));
  const BackendResult r = backend.finish();
  ASSERT_GE(r.submaps, 3u);
  EXPECT_EQ(r.report.at("map").at("model"), "tsdf");
  const TriangleMesh mesh = r.mapMesh();
  ASSERT_GT(mesh.triangles.size(), 10000u);
  ASSERT_EQ(mesh.colours.size(), mesh.vertices.size());
  ASSERT_FALSE(r.cloud.points.empty());
  // Poses from the exact odometry fused with the sequential registrations: the mesh stays on the surface to a
  // fraction of the 2 cm voxel (the registrations move the nodes by millimetres at most here).
  const Distances d = toTrueSurface(mesh.vertices);
  std::printf("back-end: %zu sub-maps, mesh %zu vertices, distance to the true surface mean %.2f mm, p99 %.2f mm\n",
              r.submaps, d.n, d.mean * 1e3, d.p99 * 1e3);
  EXPECT_LT(d.mean, 0.004) << d.mean;
  EXPECT_LT(toTrueSurface(r.cloud.points).mean, 0.004);
  // Every sub-map was closed and swapped out: the models hold only their disk indices.
  EXPECT_LT(r.report.at("map").at("model_memory_mb").get<double>(), 1.0);
}
