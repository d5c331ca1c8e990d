#include "rgbdslam/mapping/marching_cubes.h"

#include <tbb/parallel_sort.h>

#include <Eigen/Core>
#include <algorithm>
#include <tuple>
#include <unordered_map>
#include <cmath>
#include <limits>
#include <vector>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"
#include "rgbdslam/core/voxel_key.h"
#include "rgbdslam/io/ply.h"
#include "rgbdslam/mapping/tsdf_volume.h"
#include "volume_storage.h"

namespace rgbdslam {
namespace mc {

const std::array<std::array<int, 2>, 12> kEdgeCorners{{{0, 1}, {2, 3}, {4, 5}, {6, 7},  // along x
                                                      {0, 2}, {1, 3}, {4, 6}, {5, 7},  // along y
                                                      {0, 4}, {1, 5}, {2, 6}, {3, 7}}};  // along z
const std::array<int, 12> kEdgeAxis{0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2};

namespace {

Eigen::Vector3f cornerPosition(int i) { return Eigen::Vector3f(float(i & 1), float((i >> 1) & 1), float((i >> 2) & 1)); }

int edgeBetween(int a, int b) {
  for (int e = 0; e < 12; ++e)
    if ((kEdgeCorners[e][0] == a && kEdgeCorners[e][1] == b) || (kEdgeCorners[e][0] == b && kEdgeCorners[e][1] == a))
      return e;
  return -1;
}

std::array<CubeCase, 256> buildCases(bool outward_is_chain_order) {
  // The six faces, each as a cycle of corners counter-clockwise seen from outside the cube.
  std::array<std::array<int, 4>, 6> faces{};
  {
    int f = 0;
    for (int axis = 0; axis < 3; ++axis)
      for (int side = 0; side < 2; ++side) {
        const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
        const int base = side << axis;
        std::array<int, 4> cycle{base, base | (1 << a1), base | (1 << a1) | (1 << a2), base | (1 << a2)};
        const Eigen::Vector3f n = (cornerPosition(cycle[1]) - cornerPosition(cycle[0]))
                                      .cross(cornerPosition(cycle[2]) - cornerPosition(cycle[1]));
        const float outward = side ? 1.0f : -1.0f;
        if (n[axis] * outward < 0.0f) std::swap(cycle[1], cycle[3]);
        faces[f++] = cycle;
      }
  }
  std::array<CubeCase, 256> cases{};
  for (int mask = 0; mask < 256; ++mask) {
    const auto inside = [&](int c) { return ((mask >> c) & 1) != 0; };
    // next[e]: the edge a face segment leads to from edge e (each crossing edge starts exactly one segment).
    std::array<int, 12> next;
    next.fill(-1);
    for (const auto& cyc : faces) {
      // For each maximal run of inside corners along the cycle: the segment from the edge entering the run
      // to the edge leaving it. Runs never wrap to the whole face (then there is no crossing).
      for (int k = 0; k < 4; ++k) {
        const int prev = cyc[(k + 3) % 4], cur = cyc[k];
        if (!inside(cur) || inside(prev)) continue;  // cur starts a run
        int end = k;
        while (inside(cyc[(end + 1) % 4])) end = (end + 1) % 4;
        const int enter = edgeBetween(prev, cur);
        const int leave = edgeBetween(cyc[end], cyc[(end + 1) % 4]);
        next[enter] = leave;
      }
    }
    CubeCase& cc = cases[mask];
    std::array<bool, 12> done{};
    for (int start = 0; start < 12; ++start) {
      if (next[start] < 0 || done[start]) continue;
      std::vector<int> loop;
      for (int e = start; !done[e]; e = next[e]) {
        done[e] = true;
        loop.push_back(e);
      }
      // The chaining already orients every loop the same way relative to the surface (a shared face edge is
      // walked in opposite directions by the two cubes); which way is fixed once, from the one-corner case.
      if (!outward_is_chain_order) std::reverse(loop.begin(), loop.end());
      for (std::size_t i = 1; i + 1 < loop.size(); ++i) {
        cc.edges[3 * cc.triangle_count + 0] = std::int8_t(loop[0]);
        cc.edges[3 * cc.triangle_count + 1] = std::int8_t(loop[i]);
        cc.edges[3 * cc.triangle_count + 2] = std::int8_t(loop[i + 1]);
        ++cc.triangle_count;
      }
    }
  }
  return cases;
}

}  // namespace

const std::array<CubeCase, 256>& cubeCases() {
  static const std::array<CubeCase, 256> cases = [] {
    // Corner 0 alone inside: its triangle's normal must point away from corner 0, towards (1, 1, 1).
    const std::array<CubeCase, 256> chain = buildCases(true);
    const auto mid = [](int e) -> Eigen::Vector3f { return 0.5f * (cornerPosition(kEdgeCorners[e][0]) + cornerPosition(kEdgeCorners[e][1])); };
    const auto& t = chain[1].edges;
    const Eigen::Vector3f n = (mid(t[1]) - mid(t[0])).cross(mid(t[2]) - mid(t[0]));
    return n.sum() > 0.0f ? chain : buildCases(false);
  }();
  return cases;
}

}  // namespace mc

namespace {

/// A vertex on a voxel edge, named by the edge's lower voxel and axis so neighbouring cubes (and blocks) share
/// it. 20 bits per coordinate (+-524k voxels = +-5 km at 1 cm) and 2 for the axis.
std::uint64_t edgeKey(int x, int y, int z, int axis) {
  constexpr std::uint64_t kMask = (1u << 20) - 1;
  return ((std::uint64_t(x) & kMask) << 42) | ((std::uint64_t(y) & kMask) << 22) | ((std::uint64_t(z) & kMask) << 2) |
         std::uint64_t(axis);
}

struct EdgeVertex {
  std::uint64_t key;
  Eigen::Vector3f position;
  Rgb8 colour;
};

struct BlockMesh {
  std::vector<EdgeVertex> vertices;
  std::vector<std::uint64_t> corners;  // 3 edge keys per triangle
};

/// Marching cubes over one block (and the first voxel layer of its +x, +y, +z neighbours): its triangles as
/// edge keys and one vertex per key. find(coord, scratch) returns the block at coord from any tier (or null).
template <class Find>
void meshBlock(const BlockCoord& bc, float vs, Find&& find, BlockMesh& mesh) {
  const auto& cases = mc::cubeCases();
  constexpr int N = kBlockSide + 1;  // a block plus the first layer of its +x, +y, +z neighbours
  std::vector<Voxel> grid(N * N * N);
  std::vector<std::uint8_t> present(N * N * N, 0);
  VoxelBlock scratch;
  for (int dz = 0; dz < 2; ++dz)
    for (int dy = 0; dy < 2; ++dy)
      for (int dx = 0; dx < 2; ++dx) {
        const VoxelBlock* b = find(bc + BlockCoord(dx, dy, dz), scratch);
        if (!b) continue;
        for (int z = 0; z < (dz ? 1 : kBlockSide); ++z)
          for (int y = 0; y < (dy ? 1 : kBlockSide); ++y)
            for (int x = 0; x < (dx ? 1 : kBlockSide); ++x) {
              const int gi = ((z + dz * kBlockSide) * N + (y + dy * kBlockSide)) * N + (x + dx * kBlockSide);
              grid[gi] = b->voxels[VoxelBlock::index(x, y, z)];
              present[gi] = 1;
            }
      }
  const BlockCoord base = bc * kBlockSide;
  for (int z = 0; z < kBlockSide; ++z)
    for (int y = 0; y < kBlockSide; ++y)
      for (int x = 0; x < kBlockSide; ++x) {
        const Voxel* corner[8];
        int mask = 0;
        bool ok = true;
        for (int i = 0; i < 8 && ok; ++i) {
          const int gi = ((z + ((i >> 2) & 1)) * N + (y + ((i >> 1) & 1))) * N + (x + (i & 1));
          ok = present[gi] && grid[gi].weight > 0;
          corner[i] = &grid[gi];
          if (ok && grid[gi].tsdf < 0.0f) mask |= 1 << i;
        }
        if (!ok || mask == 0 || mask == 255) continue;
        const mc::CubeCase& cc = cases[mask];
        for (int t = 0; t < cc.triangle_count * 3; ++t) {
          const int e = cc.edges[t];
          const int c0 = mc::kEdgeCorners[e][0], c1 = mc::kEdgeCorners[e][1];
          const int gx = base.x() + x + (c0 & 1), gy = base.y() + y + ((c0 >> 1) & 1), gz = base.z() + z + ((c0 >> 2) & 1);
          const std::uint64_t key = edgeKey(gx, gy, gz, mc::kEdgeAxis[e]);
          mesh.corners.push_back(key);
          const float s0 = corner[c0]->tsdf, s1 = corner[c1]->tsdf;
          const float a = s0 / (s0 - s1);
          Eigen::Vector3f p{float(gx), float(gy), float(gz)};
          p[mc::kEdgeAxis[e]] += a;
          const Rgb8 k0 = corner[c0]->colour, k1 = corner[c1]->colour;
          const auto mix = [&](std::uint8_t p0, std::uint8_t p1) { return std::uint8_t(float(p0) + a * (float(p1) - float(p0)) + 0.5f); };
          mesh.vertices.push_back({key, p * vs, Rgb8{mix(k0.r, k1.r), mix(k0.g, k1.g), mix(k0.b, k1.b)}});
        }
      }
  // Up to four cubes of this block share an edge vertex: keep one per key here, so the merge below holds
  // about a third of the triangle-corner count (the peak of extractMesh was these copies, 24 B each).
  std::sort(mesh.vertices.begin(), mesh.vertices.end(),
            [](const EdgeVertex& a, const EdgeVertex& b) { return a.key < b.key; });
  mesh.vertices.erase(std::unique(mesh.vertices.begin(), mesh.vertices.end(),
                                  [](const EdgeVertex& a, const EdgeVertex& b) { return a.key == b.key; }),
                      mesh.vertices.end());
  mesh.vertices.shrink_to_fit();
  mesh.corners.shrink_to_fit();
}

}  // namespace

TriangleMesh TsdfVolume::extractMesh() const {
  const std::vector<BlockCoord> coords = blockCoords();
  const float vs = options_.voxel_size;
  const auto find = [this](const BlockCoord& c, VoxelBlock& scratch) { return findBlockAnyTier(c, scratch); };
  std::vector<BlockMesh> meshes(coords.size());
  parallelFor(0, int(coords.size()), [&](int bi) { meshBlock(coords[bi], vs, find, meshes[bi]); });
  // Merge: one vertex per edge key (the same edge computed from either side gives the same position).
  std::vector<EdgeVertex> all;
  std::size_t total = 0, total_corners = 0;
  for (const auto& m : meshes) total += m.vertices.size(), total_corners += m.corners.size();
  all.reserve(total);
  for (auto& m : meshes) {
    all.insert(all.end(), m.vertices.begin(), m.vertices.end());
    std::vector<EdgeVertex>().swap(m.vertices);  // freed as it goes: no second full copy
  }
  tbb::parallel_sort(all.begin(), all.end(), [](const EdgeVertex& a, const EdgeVertex& b) { return a.key < b.key; });
  all.erase(std::unique(all.begin(), all.end(), [](const EdgeVertex& a, const EdgeVertex& b) { return a.key == b.key; }),
            all.end());
  TriangleMesh out;
  out.vertices.reserve(all.size());
  out.colours.reserve(all.size());
  for (const auto& v : all) {
    out.vertices.push_back(v.position);
    out.colours.push_back(v.colour);
  }
  out.triangles.reserve(total_corners / 3);
  const auto indexOf = [&](std::uint64_t key) {
    return int(std::lower_bound(all.begin(), all.end(), key, [](const EdgeVertex& v, std::uint64_t k) { return v.key < k; }) -
               all.begin());
  };
  for (const auto& m : meshes)
    for (std::size_t t = 0; t + 2 < m.corners.size(); t += 3) {
      const std::array<int, 3> tri{indexOf(m.corners[t]), indexOf(m.corners[t + 1]), indexOf(m.corners[t + 2])};
      if (tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2]) continue;  // a corner exactly on the surface
      out.triangles.push_back(tri);
    }
  return out;
}

namespace {

/// Marching cubes in z-slabs of blocks, each slab's blocks in parallel and merged in (z, y, x) order, so that
/// only the vertices the next slab can still share are kept (writeMeshPly, extractMeshCloud). A block's cubes
/// reach the first voxel layer of the next block, so a vertex whose edge starts at voxel z is used by the blocks
/// of slabs floor((z - 1) / 8) and floor(z / 8) only: after slab k the vertices below z = 8 (k + 1) are done.
/// `make(const EdgeVertex&)` gives the Payload kept for an edge key (the first block to make it wins: either side
/// gives the same vertex), `triangle(a, b, c)` gets the payloads of each non-degenerate triangle,
/// `retire(Payload&)` each done vertex, in the order the vertices were made, and `slabDone(z)` follows the
/// retirements of the vertices below voxel z.
template <class Payload, class Find, class Make, class Triangle, class Retire, class SlabDone>
void streamMeshSlabs(std::vector<BlockCoord> coords, float vs, Find&& find, Make&& make, Triangle&& triangle,
                     Retire&& retire, SlabDone&& slab_done) {
  std::sort(coords.begin(), coords.end(), [](const BlockCoord& a, const BlockCoord& b) {
    return std::make_tuple(a.z(), a.y(), a.x()) < std::make_tuple(b.z(), b.y(), b.x());
  });
  std::unordered_map<std::uint64_t, Payload> live;
  std::vector<std::uint64_t> made;  // the live keys in the order their vertices were made
  // The key's z (20 bits, signed).
  const auto keyZ = [](std::uint64_t key) { return std::int32_t(std::uint32_t(key >> 2) << 12) >> 12; };
  std::vector<BlockMesh> meshes;
  const auto retireBelow = [&](std::int32_t z, bool all) {
    std::size_t kept = 0;
    for (const std::uint64_t key : made) {
      if (!all && keyZ(key) >= z) {
        made[kept++] = key;
        continue;
      }
      const auto it = live.find(key);
      retire(it->second);
      live.erase(it);
    }
    made.resize(kept);
  };
  for (std::size_t first = 0; first < coords.size();) {
    std::size_t last = first;
    while (last < coords.size() && coords[last].z() == coords[first].z()) ++last;
    meshes.assign(last - first, BlockMesh{});
    parallelFor(0, int(last - first), [&](int i) { meshBlock(coords[first + i], vs, find, meshes[i]); });
    for (BlockMesh& m : meshes) {
      for (const EdgeVertex& v : m.vertices)
        if (live.find(v.key) == live.end()) live.emplace(v.key, make(v)), made.push_back(v.key);
      for (std::size_t t = 0; t + 2 < m.corners.size(); t += 3) {
        const std::uint64_t a = m.corners[t], b = m.corners[t + 1], c = m.corners[t + 2];
        if (a == b || b == c || a == c) continue;  // a corner exactly on the surface (as extractMesh)
        triangle(live.at(a), live.at(b), live.at(c));
      }
      m = BlockMesh{};
    }
    const std::int32_t done_below = (coords[first].z() + 1) * kBlockSide;
    retireBelow(done_below, false);
    slab_done(done_below);
    first = last;
  }
  retireBelow(0, true);
  slab_done(std::numeric_limits<std::int32_t>::max());
}

}  // namespace

std::pair<std::size_t, std::size_t> TsdfVolume::writeMeshPly(const std::string& path) const {
  const auto find = [this](const BlockCoord& c, VoxelBlock& scratch) { return findBlockAnyTier(c, scratch); };
  PlyMeshWriter writer(path);
  streamMeshSlabs<std::int32_t>(
      blockCoords(), options_.voxel_size, find, [&](const EdgeVertex& v) { return writer.addVertex(v.position, v.colour); },
      [&](std::int32_t a, std::int32_t b, std::int32_t c) { writer.addTriangle(a, b, c); }, [](std::int32_t) {},
      [](std::int32_t) {});
  writer.finish();
  return {writer.vertices(), writer.triangles()};
}

PointCloud TsdfVolume::extractMeshCloud(double cell_size) const {
  if (!(cell_size > 0.0) || !std::isfinite(cell_size)) fail("mesh cloud: cell size must be > 0 (got {})", cell_size);
  const auto find = [this](const BlockCoord& c, VoxelBlock& scratch) { return findBlockAnyTier(c, scratch); };
  struct Vertex {
    Eigen::Vector3f position;
    Rgb8 colour;
    Eigen::Vector3f normal = Eigen::Vector3f::Zero();  ///< area-weighted sum of its triangles' normals
  };
  // voxelDownsample's cells, with the z index of the cell and the order of its first vertex.
  struct Cell {
    VoxelCellSum sum;
    std::int64_t z = 0;
    std::uint64_t first = 0;
  };
  const double inv = 1.0 / cell_size;
  std::unordered_map<std::uint64_t, Cell> open;
  std::uint64_t retired = 0;
  PointCloud out;
  std::vector<std::pair<std::uint64_t, std::uint64_t>> closing;  // (first, cell key)
  streamMeshSlabs<Vertex>(
      blockCoords(), options_.voxel_size, find, [](const EdgeVertex& v) { return Vertex{v.position, v.colour}; },
      [](Vertex& a, Vertex& b, Vertex& c) {
        // Unnormalised cross product: each triangle counts in proportion to its area (meshVertexCloud).
        const Eigen::Vector3f n = (b.position - a.position).cross(c.position - a.position);
        a.normal += n, b.normal += n, c.normal += n;
      },
      [&](Vertex& v) {
        const Eigen::Vector3d p = v.position.cast<double>();
        if (!p.allFinite()) return;
        if (v.normal.squaredNorm() > 0.0f) v.normal.normalize();
        const std::int64_t cz = std::int64_t(std::floor(p.z() * inv));
        const auto [it, fresh] = open.try_emplace(voxelKey(p, inv));
        Cell& cell = it->second;
        if (fresh) cell.z = cz, cell.first = retired;
        ++retired;
        cell.sum.add(p, &v.colour, &v.normal);
      },
      [&](std::int32_t done_below) {
        // Every later vertex lies at or above voxel z = done_below: the cells below it (one cell of margin) are
        // complete, and leave in the order of their first vertex.
        const bool all = done_below == std::numeric_limits<std::int32_t>::max();
        const std::int64_t below = all ? std::numeric_limits<std::int64_t>::max()
                                       : std::int64_t(std::floor(double(done_below) * options_.voxel_size * inv)) - 1;
        closing.clear();
        for (const auto& [key, cell] : open)
          if (cell.z < below) closing.emplace_back(cell.first, key);
        std::sort(closing.begin(), closing.end());
        for (const auto& [first, key] : closing) {
          const auto it = open.find(key);
          it->second.sum.appendTo(out.points, &out.colours, &out.normals);
          open.erase(it);
        }
      });
  return out;
}

PointCloud TsdfVolume::extractPointCloud() const { return meshVertexCloud(extractMesh()); }

}  // namespace rgbdslam
