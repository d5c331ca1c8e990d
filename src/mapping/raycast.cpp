// Surface prediction by ray casting (KinectFusion Sect. 3.4; InfiniTAM step 5): each pixel's ray marches from
// the near end of a min/max depth range image built from the active blocks, skips unallocated blocks whole,
// strides by the stored distance in free space, and locates the +/- zero crossing by trilinear interpolation.
#include <tbb/enumerable_thread_specific.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <type_traits>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"
#include "rgbdslam/core/simd.h"
#include "rgbdslam/mapping/tsdf_volume.h"
#include "voxel_reader.h"
#include "volume_storage.h"

namespace rgbdslam {
namespace {

/// Per-tile [near, far] depth of the active blocks' bounding spheres (InfiniTAM's "min/max depth images"
/// from projected block boxes; a sphere needs one transform per block instead of eight).
struct RangeImage {
  int tile = 8, tiles_x = 0, tiles_y = 0;
  std::vector<float> near, far;
};

}  // namespace

std::optional<float> TsdfVolume::signedDistance(const Eigen::Vector3f& p_volume, Eigen::Vector3f* gradient) const {
  const HashBlockLookup lookup(active_, *pool_);
  BasicVoxelReader reader(lookup);
  float sdf = 0.0f;
  if (!reader.trilinear(p_volume / options_.voxel_size, sdf, nullptr, gradient)) return std::nullopt;
  if (gradient) *gradient *= options_.truncation / options_.voxel_size;
  return sdf * options_.truncation;
}

RaycastResult TsdfVolume::raycast(const PinholeCamera& camera, const Eigen::Isometry3d& T_volume_cam,
                                  const RaycastOptions& options) const {
  RaycastResult out;
  raycastInto(camera, T_volume_cam, options, out);
  return out;
}

void TsdfVolume::raycastInto(const PinholeCamera& camera, const Eigen::Isometry3d& T_volume_cam,
                             const RaycastOptions& options, RaycastResult& out) const {
  if (!camera.valid()) fail("TSDF raycast: invalid camera");
  if (!T_volume_cam.matrix().allFinite()) fail("TSDF raycast: non-finite camera pose");
  const int W = camera.width, H = camera.height;
  out.depth.ensureSize(W, H);  // every pixel is written below
  out.vertices.ensureSize(W, H, Eigen::Vector3f::Zero());
  if (options.colour) out.colour.ensureSize(W, H);
  const float vs = options_.voxel_size, mu = options_.truncation, bs = blockSize();
  const float fx = float(camera.fx), fy = float(camera.fy), cx = float(camera.cx), cy = float(camera.cy);
  const Eigen::Isometry3f T_vc = T_volume_cam.cast<float>();
  const Eigen::Isometry3f T_cv = T_vc.inverse();

  // Range image.
  RangeImage range;
  const bool use_range = options.range_tile > 0;
  range.tile = std::max(1, options.range_tile);
  range.tiles_x = (W + range.tile - 1) / range.tile;
  range.tiles_y = (H + range.tile - 1) / range.tile;
  const std::size_t tiles = std::size_t(range.tiles_x) * range.tiles_y;
  if (use_range) {
    struct Partial {
      std::vector<float> near, far;
    };
    tbb::enumerable_thread_specific<Partial> partials([&] {
      return Partial{std::vector<float>(tiles, std::numeric_limits<float>::infinity()), std::vector<float>(tiles, 0.0f)};
    });
    const float radius = bs * 0.8660254f;  // half the block diagonal
    const int slots = int(pool_->capacity());
    parallelFor(0, slots, [&](int s) {
      if (pool_->tier[s] != Pool::kActive) return;
      const Eigen::Vector3f centre = ((pool_->coord[s] * kBlockSide).cast<float>() + Eigen::Vector3f::Constant(4.0f)) * vs;
      const Eigen::Vector3f pc = T_cv * centre;
      const float z_far = pc.z() + radius;
      if (z_far < options.min_depth || pc.z() - radius > options.max_depth) return;
      Partial& p = partials.local();
      int tx0 = 0, tx1 = range.tiles_x - 1, ty0 = 0, ty1 = range.tiles_y - 1;
      float z_near = options.min_depth;
      if (pc.z() - radius > options.min_depth) {  // wholly in front of the camera: a bounded footprint
        z_near = pc.z() - radius;
        // The sphere's image lies within the projection of its bounding square at the near depth.
        const float inv = 1.0f / z_near;
        const float u0 = fx * (pc.x() - radius) * inv + cx, u1 = fx * (pc.x() + radius) * inv + cx;
        const float v0 = fy * (pc.y() - radius) * inv + cy, v1 = fy * (pc.y() + radius) * inv + cy;
        const float uu0 = std::min(u0, fx * (pc.x() - radius) / z_far + cx), uu1 = std::max(u1, fx * (pc.x() + radius) / z_far + cx);
        const float vv0 = std::min(v0, fy * (pc.y() - radius) / z_far + cy), vv1 = std::max(v1, fy * (pc.y() + radius) / z_far + cy);
        if (uu1 < 0.0f || vv1 < 0.0f || uu0 >= float(W) || vv0 >= float(H)) return;
        tx0 = std::max(0, int(uu0) / range.tile);
        tx1 = std::min(range.tiles_x - 1, int(uu1) / range.tile);
        ty0 = std::max(0, int(vv0) / range.tile);
        ty1 = std::min(range.tiles_y - 1, int(vv1) / range.tile);
      }
      for (int ty = ty0; ty <= ty1; ++ty)
        for (int tx = tx0; tx <= tx1; ++tx) {
          const std::size_t t = std::size_t(ty) * range.tiles_x + tx;
          p.near[t] = std::min(p.near[t], z_near);
          p.far[t] = std::max(p.far[t], z_far);
        }
    }, 256);
    range.near.assign(tiles, std::numeric_limits<float>::infinity());
    range.far.assign(tiles, 0.0f);
    for (const Partial& p : partials)
      for (std::size_t t = 0; t < tiles; ++t) {
        range.near[t] = std::min(range.near[t], p.near[t]);
        range.far[t] = std::max(range.far[t], p.far[t]);
      }
  }

  // Each column's range tile (the hint's tiles are the same), so that no pixel divides by the tile size; in the
  // calling thread's buffer, kept from cast to cast (the tasks below reach it through this reference).
  static thread_local std::vector<int> tile_column_buffer;
  std::vector<int>& tile_column = tile_column_buffer;
  tile_column.resize(std::size_t(W));
  for (int u = 0; u < W; ++u) tile_column[std::size_t(u)] = u / range.tile;

  const Eigen::Vector3f origin_g = T_vc.translation() / vs;  // camera centre in voxel units
  const Eigen::Matrix3f R_g = T_vc.linear() / vs;
  const bool want_colour = options.colour;
  const int max_back_steps = int(std::ceil(mu / vs)) + 2;
  // Ray starts from the depth hint: the nearest valid hint depth within each ray's footprint on the hint image;
  // where the footprint has none (a hole in the frame), the nearest within the ray's range tile; where the tile
  // has none either, the ray is not cast.
  const DepthImage* hint = options.depth_hint;
  if (hint && hint->empty()) hint = nullptr;
  const float hint_margin = options.hint_margin;
  if (hint && !(hint_margin >= 0.0f)) fail("TSDF raycast: hint_margin must be >= 0 (got {})", hint_margin);
  // The calling thread's buffer, kept from frame to frame; the tasks below reach it through this reference.
  static thread_local std::vector<float> hint_buffer;
  std::vector<float>& ray_hint = hint_buffer;
  if (hint) {
    ray_hint.resize(std::size_t(W) * H);  // every element is written below
    const float sx = float(hint->width()) / float(W), sy = float(hint->height()) / float(H);
    const int tile = std::max(1, options.range_tile);
    const int tiles_x = (W + tile - 1) / tile, tiles_y = (H + tile - 1) / tile;
    // One task per row of tiles: its rays' footprint minima, the tiles' minima, then the fill of its holes.
    parallelFor(0, tiles_y, [&](int ty) {
      const int v_begin = ty * tile, v_end = std::min(H, v_begin + tile);
      std::vector<float> tile_hint(std::size_t(tiles_x), std::numeric_limits<float>::infinity());
      // The usual case (a half-resolution prediction): each footprint is 2x2 hint pixels, their minimum taken
      // without branches (an invalid depth counts as infinitely far, as in the general loops).
      const bool half = hint->width() == 2 * W && hint->height() == 2 * H;
      constexpr float kFar = std::numeric_limits<float>::infinity();
      for (int v = v_begin; v < v_end; ++v) {
        float* row = ray_hint.data() + std::size_t(v) * W;
        if (half) {
          const float* r0 = hint->row(2 * v);
          const float* r1 = hint->row(2 * v + 1);
          for (int u = 0; u < W; ++u) {
            const float a = r0[2 * u], b = r0[2 * u + 1], c = r1[2 * u], d = r1[2 * u + 1];
            const float nearest = std::min(std::min(validDepth(a) ? a : kFar, validDepth(b) ? b : kFar),
                                           std::min(validDepth(c) ? c : kFar, validDepth(d) ? d : kFar));
            row[u] = std::isfinite(nearest) ? nearest : 0.0f;
          }
        } else {
          const int y0 = std::min(hint->height() - 1, int(float(v) * sy));
          const int y1 = std::clamp(int(float(v + 1) * sy), y0 + 1, hint->height());
          for (int u = 0; u < W; ++u) {
            const int x0 = std::min(hint->width() - 1, int(float(u) * sx));
            const int x1 = std::clamp(int(float(u + 1) * sx), x0 + 1, hint->width());
            float nearest = kFar;
            for (int y = y0; y < y1; ++y)
              for (int x = x0; x < x1; ++x)
                if (const float d = (*hint)(x, y); validDepth(d)) nearest = std::min(nearest, d);
            row[u] = std::isfinite(nearest) ? nearest : 0.0f;
          }
        }
        for (int u = 0; u < W; ++u)
          if (row[u] > 0.0f) tile_hint[tile_column[u]] = std::min(tile_hint[tile_column[u]], row[u]);
      }
      for (int v = v_begin; v < v_end; ++v) {
        float* row = ray_hint.data() + std::size_t(v) * W;
        for (int u = 0; u < W; ++u)
          if (row[u] == 0.0f && std::isfinite(tile_hint[tile_column[u]])) row[u] = tile_hint[tile_column[u]];
      }
    });
  }
  // A ray's march is a chain of dependent voxel reads (each step's length is the last read's distance), so rays
  // are marched several at a time: as the lanes of a vector (raycast_kernels.h, with the dense block grid), or
  // else a row's rays four at a time in lockstep, the reads of different rays overlapping in the CPU instead of
  // waiting on each other. Each ray takes exactly the steps it would alone; only the order differs.
  struct Ray {
    int u = 0, step = 0;
    float z = 0.0f, z_end = 0.0f, block_dz = 0.0f, mu_dz = 0.0f, voxel_dz = 0.0f, prev_z = 0.0f;
    float prev_sdf = 0.0f, sdf = 0.0f;  // nearest-voxel distances at prev_z (>= 0) and, after a hit, at z (< 0)
    bool prev_valid = false;
    Eigen::Vector3f dir = Eigen::Vector3f::Zero(), dir_g = Eigen::Vector3f::Zero();
  };
  enum class March { On, Hit, Miss };
  // Ray r's point at depth zz, in voxel units of the volume.
  const auto pointAt = [&](const Ray& r, float zz) -> Eigen::Vector3f { return origin_g + r.dir_g * zz; };
  const auto cast = [&](const auto& lookup) {
    using Reader = BasicVoxelReader<std::decay_t<decltype(lookup)>>;
    // A block-sized stride landed behind the surface (at r.z, distance sdf), inside its band: walk back to the
    // front side. True (and the bracket set) when a sample in front is found.
    const auto walkBack = [&](Ray& r, Reader& reader, float sdf) -> bool {
      float zb = r.z, z_behind = r.z, sdf_behind = sdf;
      for (int back = 0; back < max_back_steps; ++back) {
        zb -= r.voxel_dz;
        const Eigen::Vector3f gb = pointAt(r, zb);
        const Voxel* vb = reader.voxel(fastFloor(gb.x() + 0.5f), fastFloor(gb.y() + 0.5f), fastFloor(gb.z() + 0.5f));
        if (!vb || vb->weight == 0) break;
        if (vb->tsdf >= 0.0f) {
          r.prev_valid = true;
          r.prev_z = zb, r.prev_sdf = vb->tsdf;
          r.z = z_behind, r.sdf = sdf_behind;  // the nearest sample behind the crossing
          return true;
        }
        z_behind = zb, sdf_behind = vb->tsdf;
      }
      return false;
    };
    // One step of the march (Sect. 3.4: step by the stored distance in free space, stop at the +/- crossing).
    const auto advance = [&](Ray& r, Reader& reader) -> March {
      if (!(r.step < raycast_kernels::kMaxSteps && r.z <= r.z_end)) return March::Miss;
      ++r.step;
      const Eigen::Vector3f g = pointAt(r, r.z);
      const Voxel* vox = reader.voxel(fastFloor(g.x() + 0.5f), fastFloor(g.y() + 0.5f), fastFloor(g.z() + 0.5f));
      if (!vox) {  // unallocated block: nothing within it
        r.prev_valid = false;
        r.z += r.block_dz;
        // The run of unallocated blocks that follows (free space) is crossed here, by the same block-sized
        // strides, instead of one stride per round of the lanes: the samples are the same (so is the result),
        // without the other lanes' steps and branches between them, and each stride reads one bit
        // (DenseBlockLookup::allocated). Two thirds of the steps of a cast without a depth hint are such strides
        // (docs/mapping.md).
        while (r.step < raycast_kernels::kMaxSteps && r.z <= r.z_end) {
          const Eigen::Vector3f gn = pointAt(r, r.z);
          if (reader.allocated(fastFloor(gn.x() + 0.5f), fastFloor(gn.y() + 0.5f), fastFloor(gn.z() + 0.5f))) break;
          ++r.step;
          r.z += r.block_dz;
        }
        return March::On;
      }
      if (vox->weight == 0) {  // unobserved voxel: treated as free space beyond mu (InfiniTAM)
        r.prev_valid = false;
        r.z += r.mu_dz;
        return March::On;
      }
      const float sdf = vox->tsdf;
      if (sdf < 0.0f) {
        if (r.prev_valid) {
          r.sdf = sdf;
          return March::Hit;
        }
        if (sdf > -1.0f && walkBack(r, reader, sdf)) return March::Hit;
        r.z += r.voxel_dz;  // inside or behind a surface without a front crossing: keep looking
        return March::On;
      }
      r.prev_valid = true;
      r.prev_z = r.z, r.prev_sdf = sdf;
      r.z += std::max(r.voxel_dz, sdf * r.mu_dz);
      return March::On;
    };
    // The crossing of a ray that hit, written to its pixel of row v.
    const auto write = [&](const Ray& r, int v, float zs, const Eigen::Vector3f& c) {
      out.depth.row(v)[r.u] = zs;
      out.vertices.row(v)[r.u] = r.dir * zs;
      if (want_colour)
        out.colour.row(v)[r.u] = Rgb8{std::uint8_t(std::clamp(c.x() + 0.5f, 0.0f, 255.0f)),
                                      std::uint8_t(std::clamp(c.y() + 0.5f, 0.0f, 255.0f)),
                                      std::uint8_t(std::clamp(c.z() + 0.5f, 0.0f, 255.0f))};
    };
    // The crossing where the Newton refinement does not apply (finish() below; a lane of the vector march whose
    // raycast_kernels::refineHits did not refine it).
    const auto bracket = [&](const Ray& r, Reader& reader, int v) {
      // Bracket [a, b] with trilinear values sa > 0 > sb (nearest-voxel signs and trilinear ones can differ by
      // up to a voxel), then false position.
      float a = r.prev_z, b = r.z, sa = 0.0f, sb = 0.0f;
      int tries = 0;
      while (!(reader.trilinear(pointAt(r, b), sb) && sb < 0.0f) && ++tries < 4) b += r.voxel_dz;
      if (tries == 4) return;
      tries = 0;
      while (!(reader.trilinear(pointAt(r, a), sa) && sa > 0.0f) && ++tries < 4) a -= r.voxel_dz;
      if (tries == 4) return;
      // One false-position step on the bracket (it spans at most a few voxels, where the field is near linear).
      // The colour comes from that evaluation too: the second estimate moves by a small fraction of a voxel,
      // well within the colour's own smoothing, and a fourth trilinear read per ray costs ~5 % of the ray cast.
      float zs = a + (b - a) * sa / (sa - sb);
      float ss = 0.0f;
      Eigen::Vector3f c = Eigen::Vector3f::Zero();
      bool have_colour = false;
      if (reader.trilinear(pointAt(r, zs), ss, want_colour ? &c : nullptr)) {
        have_colour = true;
        if (ss > 0.0f) a = zs, sa = ss;
        else b = zs, sb = ss;
        zs = a + (b - a) * sa / (sa - sb);
      }
      if (want_colour && !have_colour && !reader.trilinear(pointAt(r, zs), ss, &c)) c.setZero();
      write(r, v, zs, c);
    };
    const auto finish = [&](const Ray& r, Reader& reader, int v) {
      {
        // One trilinear read: false position on the march's own nearest-voxel samples (within ~half a voxel of
        // the crossing), then one Newton step on the trilinear field, whose gradient comes from the same eight
        // corners. Trilinear interpolation reproduces a linear field exactly, so near a locally planar surface
        // this lands where repeated false position on trilinear values would, at a third of the voxel reads.
        float zs = r.prev_z + (r.z - r.prev_z) * r.prev_sdf / (r.prev_sdf - r.sdf);
        float ss = 0.0f;
        Eigen::Vector3f c = Eigen::Vector3f::Zero(), gradient;
        if (reader.trilinear(pointAt(r, zs), ss, want_colour ? &c : nullptr, &gradient)) {
          const float slope = gradient.dot(r.dir_g);  // d(sdf)/dz along the ray
          const float dz = ss / slope;
          // A step of at most a voxel towards a field that falls along the ray; otherwise (grazing rays, a
          // second surface within the cell) the bracketed search below.
          if (slope < 0.0f && std::abs(dz) <= r.voxel_dz) {
            zs -= dz;
            // A step of over half a voxel may have left the cell whose field it extrapolated: one more Newton
            // step from there (a second read).
            Eigen::Vector3f g2;
            if (std::abs(dz) > 0.5f * r.voxel_dz && reader.trilinear(pointAt(r, zs), ss, nullptr, &g2)) {
              const float slope2 = g2.dot(r.dir_g), dz2 = ss / slope2;
              if (slope2 < 0.0f && std::abs(dz2) <= r.voxel_dz) zs -= dz2;
            }
            write(r, v, zs, c);
            return;
          }
        }
      }
      bracket(r, reader, v);
    };
    // Each ray's direction (u - cx) / fx, (v - cy) / fy, 1: the x part per column (in the calling thread's
    // buffer, kept from cast to cast), the y part per row.
    static thread_local std::vector<float> ray_x_buffer;
    std::vector<float>& ray_x = ray_x_buffer;
    ray_x.resize(std::size_t(W));
    for (int u = 0; u < W; ++u) ray_x[std::size_t(u)] = (float(u) - cx) / fx;
    // 1 / |direction| of every pixel's ray, which depends on the intrinsics only: kept from cast to cast for the
    // same camera (in the calling thread's buffer), instead of a square root and a division per ray.
    struct InverseRayLengths {
      int w = 0, h = 0;
      float fx = 0, fy = 0, cx = 0, cy = 0;
      std::vector<float> values;
    };
    static thread_local InverseRayLengths inverse_lengths_buffer;
    InverseRayLengths& inverse_lengths = inverse_lengths_buffer;
    if (inverse_lengths.w != W || inverse_lengths.h != H || inverse_lengths.fx != fx || inverse_lengths.fy != fy ||
        inverse_lengths.cx != cx || inverse_lengths.cy != cy) {
      inverse_lengths = InverseRayLengths{W, H, fx, fy, cx, cy, std::vector<float>(std::size_t(W) * H)};
      for (int v = 0; v < H; ++v) {
        const float ray_y = (float(v) - cy) / fy;
        for (int u = 0; u < W; ++u)
          inverse_lengths.values[std::size_t(v) * W + u] = 1.0f / Eigen::Vector3f(ray_x[std::size_t(u)], ray_y, 1.0f).norm();
      }
    }
    // What the rays of row v share: their direction's y, the first range tile of their tile row, their hint row
    // (null without a hint) and their inverse lengths.
    struct RowRays {
      float ray_y = 0.0f;
      std::size_t tile_row = 0;
      const float *hint = nullptr, *inverse_lengths = nullptr;
    };
    const auto rowRays = [&](int v) {
      return RowRays{(float(v) - cy) / fy, std::size_t(v / range.tile) * range.tiles_x,
                     hint ? ray_hint.data() + std::size_t(v) * W : nullptr,
                     inverse_lengths.values.data() + std::size_t(v) * W};
    };
    // The ray of pixel u of a row, or false where it is not cast (out of the range tile's span, or no hint near it).
    const auto makeRay = [&](Ray& r, const RowRays& row, int u) -> bool {
      r = Ray{};
      r.u = u;
      r.z = options.min_depth, r.z_end = options.max_depth;
      if (use_range) {
        const std::size_t t = row.tile_row + std::size_t(tile_column[std::size_t(u)]);
        r.z = std::max(r.z, range.near[t]);
        r.z_end = std::min(r.z_end, range.far[t]);
        if (!(r.z <= r.z_end)) return false;
      }
      // The frame shows nothing near this ray (see RaycastOptions::depth_hint).
      if (row.hint && row.hint[u] == 0.0f) return false;
      r.dir = Eigen::Vector3f(ray_x[std::size_t(u)], row.ray_y, 1.0f);
      const float inv_len = row.inverse_lengths[u];  // 1 / r.dir.norm()
      // Steps are given along the ray in metres; convert them to increments of z.
      r.block_dz = bs * inv_len, r.mu_dz = mu * inv_len, r.voxel_dz = vs * inv_len;
      if (row.hint) r.z = std::max(r.z, row.hint[u] - hint_margin * r.mu_dz);
      r.dir_g = R_g * r.dir;
      return true;
    };
    const auto clearRow = [&](int v) {
      float* drow = out.depth.row(v);
      Eigen::Vector3f* vrow = out.vertices.row(v);
      std::fill(drow, drow + W, 0.0f);
      std::fill(vrow, vrow + W, Eigen::Vector3f::Zero());
      if (want_colour) std::fill(out.colour.row(v), out.colour.row(v) + W, Rgb8{});
    };
    // The vector march (raycast_kernels.h): rays as lanes of a few rows at a time; each lane that hits, misses or
    // must walk back is handled here and takes the next ray. The same samples as the per-ray march below.
    if constexpr (std::is_same_v<std::decay_t<decltype(lookup)>, DenseBlockLookup>) {
      if (lookup.hasIds()) {
        raycast_kernels::MarchGrid grid = lookup.marchGrid();
        for (int c = 0; c < 3; ++c) grid.origin[c] = origin_g[c];
        using raycast_kernels::MarchLanes;
        constexpr int kRows = 4;
        parallelFor(0, (H + kRows - 1) / kRows, [&](int chunk) {
          const int v_begin = chunk * kRows, v_end = std::min(H, v_begin + kRows);
          for (int v = v_begin; v < v_end; ++v) clearRow(v);
          Reader reader(lookup);
          MarchLanes lanes{};  // idle lanes are loaded with the others
          // The crossings found, refined a vector at a time (raycast_kernels::refineHits) once the batch is full:
          // in the march's lanes only about one in four hits per step.
          MarchLanes hits{};
          raycast_kernels::RefinedLanes refined;
          Ray hit_rays[MarchLanes::kLanes];
          int hit_v[MarchLanes::kLanes], n_hits = 0;
          const auto flushHits = [&] {
            raycast_kernels::refineHits(grid, hits, want_colour, refined);
            for (int h = 0; h < n_hits; ++h) {
              if (refined.done[h])
                write(hit_rays[h], hit_v[h], refined.zs[h], Eigen::Vector3f(refined.r[h], refined.g[h], refined.b[h]));
              else
                bracket(hit_rays[h], reader, hit_v[h]);
              hits.state[h] = raycast_kernels::kIdle;
            }
            n_hits = 0;
          };
          Ray rays[MarchLanes::kLanes];
          int ray_v[MarchLanes::kLanes];
          int next_v = v_begin, next_u = 0;
          RowRays row = rowRays(v_begin);  // next_v's, computed when the row starts
          const auto take = [&](int k) {
            while (next_v < v_end) {
              if (next_u == W) {
                ++next_v, next_u = 0;
                if (next_v < v_end) row = rowRays(next_v);
                continue;
              }
              const int v = next_v, u = next_u++;
              Ray& r = rays[k];
              if (!makeRay(r, row, u)) continue;
              ray_v[k] = v;
              lanes.z[k] = r.z, lanes.z_end[k] = r.z_end;
              lanes.block_dz[k] = r.block_dz, lanes.mu_dz[k] = r.mu_dz, lanes.voxel_dz[k] = r.voxel_dz;
              lanes.prev_z[k] = 0.0f, lanes.prev_sdf[k] = 0.0f, lanes.sdf[k] = 0.0f;
              lanes.dir_x[k] = r.dir_g.x(), lanes.dir_y[k] = r.dir_g.y(), lanes.dir_z[k] = r.dir_g.z();
              lanes.step[k] = 0, lanes.prev_valid[k] = 0;
              lanes.state[k] = raycast_kernels::kOn;
              return;
            }
            lanes.state[k] = raycast_kernels::kIdle;
          };
          const auto addHit = [&](int k) {
            const Ray& r = rays[k];
            const int h = n_hits++;
            hit_rays[h] = r, hit_v[h] = ray_v[k];
            hits.state[h] = raycast_kernels::kHit;
            hits.prev_z[h] = r.prev_z, hits.z[h] = r.z, hits.prev_sdf[h] = r.prev_sdf, hits.sdf[h] = r.sdf;
            hits.dir_x[h] = r.dir_g.x(), hits.dir_y[h] = r.dir_g.y(), hits.dir_z[h] = r.dir_g.z();
            hits.voxel_dz[h] = r.voxel_dz;
            if (n_hits == MarchLanes::kLanes) flushHits();
          };
          for (int k = 0; k < MarchLanes::kLanes; ++k) take(k);
          for (bool any = true; any;) {
            raycast_kernels::marchStep(grid, lanes);
            any = lanes.marching != 0;
            // Only the lanes whose march ended this step (the kernel's bit mask).
            for (std::uint64_t ended = lanes.finished; ended != 0; ended &= ended - 1) {
              const int k = __builtin_ctzll(ended);
              const std::int32_t state = lanes.state[k];
              Ray& r = rays[k];
              if (state == raycast_kernels::kBehind) {
                r.z = lanes.z[k];
                if (!walkBack(r, reader, lanes.sdf[k])) {
                  lanes.z[k] = r.z + r.voxel_dz;  // as advance(): keep looking
                  lanes.state[k] = raycast_kernels::kOn;
                  any = true;
                  continue;
                }
                addHit(k);  // the bracket walkBack() found
              } else if (state == raycast_kernels::kHit) {
                r.prev_z = lanes.prev_z[k], r.prev_sdf = lanes.prev_sdf[k];
                r.z = lanes.z[k], r.sdf = lanes.sdf[k];
                addHit(k);
              }
              take(k);
              any = any || lanes.state[k] != raycast_kernels::kIdle;
            }
          }
          if (n_hits > 0) flushHits();
        });
        return;
      }
    }
    parallelFor(0, H, [&](int v) {
      clearRow(v);
      const RowRays row = rowRays(v);
      // The row's rays, made as the lanes take them (pixels without a range or a hint are passed over).
      int next_u = 0;
      const auto start = [&](Ray& r) -> bool {
        while (next_u < W)
          if (makeRay(r, row, next_u++)) return true;
        return false;
      };
      constexpr int kLanes = 4;
      Ray lane[kLanes];
      Reader readers[kLanes] = {Reader(lookup), Reader(lookup), Reader(lookup), Reader(lookup)};
      bool live[kLanes] = {};
      for (int k = 0; k < kLanes; ++k) live[k] = start(lane[k]);
      for (bool any = true; any;) {
        any = false;
        for (int k = 0; k < kLanes; ++k) {
          if (!live[k]) continue;
          any = true;
          const March m = advance(lane[k], readers[k]);
          if (m == March::On) continue;
          if (m == March::Hit) finish(lane[k], readers[k], v);
          live[k] = start(lane[k]);
        }
      }
    });
  };
  // The dense grid of the active blocks (voxel_reader.h) unless its bounding box is huge (a scattered active
  // region): 4 Mi cells, 32 MiB of pointers.
  constexpr std::size_t kMaxDenseCells = std::size_t(1) << 22;
  static thread_local DenseBlockLookup dense;
  if (options.dense_block_lookup && dense.build(*pool_, kMaxDenseCells, /*with_ids=*/!simd::scalar())) cast(dense);
  else cast(HashBlockLookup(active_, *pool_));
  if (options.normals) computeNormalMapInto(out.vertices, options.max_normal_jump, out.normals);
}

ColourImage shadeRaycast(const RaycastResult& raycast) {
  const int W = raycast.depth.width(), H = raycast.depth.height();
  ColourImage image(W, H);
  const bool has_colour = raycast.colour.width() == W && raycast.colour.height() == H;
  const bool has_normals = raycast.normals.width() == W && raycast.normals.height() == H;
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      if (!validDepth(raycast.depth(u, v))) continue;
      float shade = 1.0f;
      if (has_normals && validNormal(raycast.normals(u, v)))
        shade = 0.3f + 0.7f * std::max(0.0f, -raycast.normals(u, v).dot(raycast.vertices(u, v).normalized()));
      const Rgb8 albedo = has_colour ? raycast.colour(u, v) : Rgb8{200, 200, 200};
      image(u, v) = Rgb8{std::uint8_t(albedo.r * shade), std::uint8_t(albedo.g * shade), std::uint8_t(albedo.b * shade)};
    }
  return image;
}

}  // namespace rgbdslam
