// Highway version of raycast_kernels.h's march step. Compiled with -ffp-contract=off (src/mapping/CMakeLists.txt)
// and the scalar operation order, so every lane takes the scalar step's samples bit for bit.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "mapping/raycast_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include "core/gather-inl.h"

#include "mapping/raycast_kernels.h"
#include "rgbdslam/core/simd.h"

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::raycast_kernels {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;
using simd_gather::HWY_NAMESPACE::Gather;

const char* TargetName() { return hwy::TargetName(HWY_TARGET); }

// fastFloor: truncation, minus one where that rounded up (negative non-integers).
template <class D>
hn::Vec<hn::RebindToSigned<D>> FloorToInt(D d, hn::Vec<D> x) {
  const hn::RebindToSigned<D> di;
  const auto i = hn::ConvertTo(di, x);
  return hn::Add(i, hn::VecFromMask(di, hn::RebindMask(di, hn::Lt(x, hn::ConvertTo(d, i)))));  // + -1
}

// blockId() for the lanes of `look`: -1 for the others and where the grid has no block. Lanes not looking read
// cell 0 (it exists) and ignore it.
template <class DI, class MI>
hn::Vec<DI> BlockIds(DI di, const MarchGrid& g, MI look, hn::Vec<DI> x, hn::Vec<DI> y, hn::Vec<DI> z) {
  const hn::RebindToUnsigned<DI> du;
  const auto bx = hn::BitCast(du, hn::Sub(hn::ShiftRight<3>(x), hn::Set(di, g.ox)));
  const auto by = hn::BitCast(du, hn::Sub(hn::ShiftRight<3>(y), hn::Set(di, g.oy)));
  const auto bz = hn::BitCast(du, hn::Sub(hn::ShiftRight<3>(z), hn::Set(di, g.oz)));
  const auto nx = hn::Set(du, g.nx), ny = hn::Set(du, g.ny);
  const auto in_grid = hn::And(hn::And(hn::Lt(bx, nx), hn::Lt(by, ny)), hn::Lt(bz, hn::Set(du, g.nz)));
  const auto looking = hn::And(look, hn::RebindMask(di, in_grid));
  const auto cell = hn::BitCast(di, hn::Add(hn::Mul(hn::Add(hn::Mul(bz, ny), by), nx), bx));
  const auto none = hn::Set(di, -1);
  return hn::IfThenElse(looking, Gather(di, g.ids, hn::IfThenElseZero(looking, cell)), none);
}

// The index of voxel (x, y, z)'s first word in block `id` (0 where `have` is false: word 0 exists).
template <class DI, class MI>
hn::Vec<DI> VoxelWord(DI di, MI have, hn::Vec<DI> id, hn::Vec<DI> x, hn::Vec<DI> y, hn::Vec<DI> z) {
  const auto seven = hn::Set(di, 7);
  const auto voxel = hn::Add(hn::ShiftLeft<3>(hn::Add(hn::ShiftLeft<3>(hn::And(z, seven)), hn::And(y, seven))),
                             hn::And(x, seven));
  return hn::IfThenElseZero(have, hn::Add(hn::Mul(id, hn::Set(di, kWordsPerBlock)), hn::ShiftLeft<1>(voxel)));
}

// A voxel's two words (VoxelWord's index: the TSDF's bits, then weight | colour) are read as one 64-bit element.
using simd_gather::HWY_NAMESPACE::GatherAdjacent;

void MarchStep(const MarchGrid& g, MarchLanes& l) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  const hn::RebindToUnsigned<decltype(d)> du;
  const int N = int(hn::Lanes(d));
  if (MarchLanes::kLanes % N != 0) return marchStepScalar(g, l);
  const auto on = hn::Set(di, kOn), hit = hn::Set(di, kHit), miss = hn::Set(di, kMiss), behind = hn::Set(di, kBehind);
  const auto zero = hn::Zero(d), half = hn::Set(d, 0.5f), minus_one = hn::Set(d, -1.0f);
  const auto one_i = hn::Set(di, 1), none = hn::Set(di, -1);
  const auto origin_x = hn::Set(d, g.origin[0]), origin_y = hn::Set(d, g.origin[1]), origin_z = hn::Set(d, g.origin[2]);
  const auto max_steps = hn::Set(di, kMaxSteps);
  const auto byte = hn::Set(du, 0xFFu);
  // Three passes over the lanes' vectors, so that the gathers of different vectors are issued back to back and
  // wait together: each vector's block ids, then its voxel words, then its step (a step is a chain of two
  // dependent gathers; in one pass per vector the next vector's gathers wait behind this one's arithmetic).
  constexpr int kMax = MarchLanes::kLanes;
  HWY_ALIGN std::int32_t ids[kMax], xs[kMax], ys[kMax], zs[kMax], metas[kMax], tsdfs[kMax];
  const auto lanePosition = [&](int k, hn::Vec<decltype(di)>& x, hn::Vec<decltype(di)>& y, hn::Vec<decltype(di)>& zi,
                                hn::Mask<decltype(di)>& active) {
    const auto state = hn::Load(di, l.state + k);
    const auto z = hn::Load(d, l.z + k);
    const auto step = hn::Load(di, l.step + k);
    const auto in_range = hn::And(hn::RebindMask(di, hn::Le(z, hn::Load(d, l.z_end + k))), hn::Lt(step, max_steps));
    active = hn::And(hn::Eq(state, on), in_range);
    const auto gx = hn::Add(origin_x, hn::Mul(hn::Load(d, l.dir_x + k), z));
    const auto gy = hn::Add(origin_y, hn::Mul(hn::Load(d, l.dir_y + k), z));
    const auto gz = hn::Add(origin_z, hn::Mul(hn::Load(d, l.dir_z + k), z));
    x = FloorToInt(d, hn::Add(gx, half)), y = FloorToInt(d, hn::Add(gy, half));
    zi = FloorToInt(d, hn::Add(gz, half));
  };
  for (int k = 0; k < kMax; k += N) {
    hn::Vec<decltype(di)> x, y, zi;
    hn::Mask<decltype(di)> active;
    lanePosition(k, x, y, zi, active);
    hn::Store(BlockIds(di, g, active, x, y, zi), di, ids + k);
    hn::Store(x, di, xs + k), hn::Store(y, di, ys + k), hn::Store(zi, di, zs + k);
  }
  for (int k = 0; k < kMax; k += N) {
    const auto id = hn::Load(di, ids + k);
    const auto safe_word = VoxelWord(di, hn::Gt(id, none), id, hn::Load(di, xs + k), hn::Load(di, ys + k), hn::Load(di, zs + k));
    hn::Vec<decltype(du)> tsdf_bits, meta;
    GatherAdjacent(du, g.words, safe_word, tsdf_bits, meta);
    hn::Store(hn::BitCast(di, meta), di, metas + k);
    hn::Store(hn::BitCast(di, tsdf_bits), di, tsdfs + k);
  }
  for (int k = 0; k < MarchLanes::kLanes; k += N) {
    const auto state = hn::Load(di, l.state + k);
    auto active = hn::Eq(state, on);
    if (hn::AllFalse(di, active)) continue;
    const auto z = hn::Load(d, l.z + k);
    auto step = hn::Load(di, l.step + k);
    const auto in_range = hn::And(hn::RebindMask(di, hn::Le(z, hn::Load(d, l.z_end + k))), hn::Lt(step, max_steps));
    auto new_state = hn::IfThenElse(hn::AndNot(in_range, active), miss, state);
    active = hn::And(active, in_range);
    step = hn::Sub(step, hn::VecFromMask(di, active));  // + 1
    const auto id = hn::Load(di, ids + k);
    const auto allocated = hn::Gt(id, none);
    const auto meta = hn::BitCast(du, hn::IfThenElseZero(allocated, hn::Load(di, metas + k)));
    const auto observed = hn::And(allocated, hn::RebindMask(di, hn::Ne(hn::And(meta, byte), hn::Zero(du))));
    const auto sdf = hn::BitCast(d, hn::IfThenElseZero(observed, hn::Load(di, tsdfs + k)));
    const auto observed_f = hn::RebindMask(d, observed);
    const auto negative = hn::And(observed_f, hn::Lt(sdf, zero));
    const auto prev_valid = hn::Ne(hn::Load(di, l.prev_valid + k), hn::Zero(di));
    const auto negative_i = hn::RebindMask(di, negative);
    const auto is_hit = hn::And(negative_i, prev_valid);
    const auto is_behind = hn::AndNot(prev_valid, hn::And(negative_i, hn::RebindMask(di, hn::Gt(sdf, minus_one))));
    new_state = hn::IfThenElse(is_hit, hit, hn::IfThenElse(is_behind, behind, new_state));
    const auto front = hn::AndNot(negative, observed_f);  // an observed voxel in front of a surface
    // The next z: a block's edge, mu, a voxel (inside without a front crossing), or the stored distance.
    const auto stride = hn::Mul(sdf, hn::Load(d, l.mu_dz + k));
    const auto voxel_dz = hn::Load(d, l.voxel_dz + k);
    auto dz = hn::IfThenElse(hn::Lt(voxel_dz, stride), stride, voxel_dz);
    dz = hn::IfThenElse(negative, voxel_dz, dz);
    dz = hn::IfThenElse(hn::RebindMask(d, hn::AndNot(observed, allocated)), hn::Load(d, l.mu_dz + k), dz);
    dz = hn::IfThenElse(hn::RebindMask(d, hn::AndNot(allocated, active)), hn::Load(d, l.block_dz + k), dz);
    const auto moves = hn::AndNot(hn::Or(is_hit, is_behind), active);  // the lanes that step on
    hn::Store(hn::IfThenElse(hn::RebindMask(d, moves), hn::Add(z, dz), z), d, l.z + k);
    hn::Store(step, di, l.step + k);
    hn::Store(new_state, di, l.state + k);
    // prev_valid: cleared by an unallocated block or an unobserved voxel, set by a voxel in front.
    const auto front_i = hn::RebindMask(di, front);
    const auto clears = hn::AndNot(observed, active);
    hn::Store(hn::IfThenElse(front_i, one_i, hn::IfThenElseZero(hn::Not(clears), hn::Load(di, l.prev_valid + k))), di,
              l.prev_valid + k);
    hn::Store(hn::IfThenElse(front, z, hn::Load(d, l.prev_z + k)), d, l.prev_z + k);
    hn::Store(hn::IfThenElse(front, sdf, hn::Load(d, l.prev_sdf + k)), d, l.prev_sdf + k);
    hn::Store(hn::IfThenElse(hn::RebindMask(d, hn::Or(is_hit, is_behind)), sdf, hn::Load(d, l.sdf + k)), d, l.sdf + k);
  }
  // summariseLanes(): the lanes whose march ended (neither On nor Idle), and whether any is still On.
  std::uint64_t finished = 0;
  bool marching = false;
  for (int k = 0; k < MarchLanes::kLanes; k += N) {
    const auto state = hn::Load(di, l.state + k);
    marching = marching || !hn::AllFalse(di, hn::Eq(state, on));
    const auto ended = hn::AndNot(hn::Eq(state, on), hn::Ne(state, hn::Set(di, kIdle)));
    if (hn::AllFalse(di, ended)) continue;
    std::uint8_t bits[8] = {};
    hn::StoreMaskBits(di, ended, bits);
    std::uint64_t mask = 0;
    __builtin_memcpy(&mask, bits, sizeof(mask));  // little-endian: bit j is lane j of this vector
    finished |= (N >= 64 ? mask : mask & ((std::uint64_t(1) << N) - 1)) << k;
  }
  l.finished = finished, l.marching = marching ? 1 : 0;
}

// The trilinear read of trilinearScalar for the lanes of `active` at p (voxel units): `ok` where every corner
// has a block and an observation; the sums in the scalar order (corner 0 to 7, from zero).
template <class D, class M>
struct Trilinear {
  hn::Vec<D> s, c[3], grad[3];
  M ok;
};

template <class D, class M>
Trilinear<D, M> TrilinearAt(D d, const MarchGrid& g, M active, hn::Vec<D> px, hn::Vec<D> py, hn::Vec<D> pz,
                            bool colour, bool gradient) {
  const hn::RebindToSigned<D> di;
  const hn::RebindToUnsigned<D> du;
  const auto one_i = hn::Set(di, 1), none = hn::Set(di, -1);
  const auto x0 = FloorToInt(d, px), y0 = FloorToInt(d, py), z0 = FloorToInt(d, pz);
  const auto ax = hn::Sub(px, hn::ConvertTo(d, x0)), ay = hn::Sub(py, hn::ConvertTo(d, y0)),
             az = hn::Sub(pz, hn::ConvertTo(d, z0));
  const auto one = hn::Set(d, 1.0f);
  const hn::Vec<D> wx[2] = {hn::Sub(one, ax), ax}, wy[2] = {hn::Sub(one, ay), ay}, wz[2] = {hn::Sub(one, az), az};
  const auto byte = hn::Set(du, 0xFFu);
  Trilinear<D, M> r;
  r.s = hn::Zero(d);
  for (auto& v : r.c) v = hn::Zero(d);
  for (auto& v : r.grad) v = hn::Zero(d);
  // Every corner is read for every active lane, its block ids first, then its words, so that the gathers of the
  // eight corners are independent and wait together; `ok` gathers the outcome (a lane with a missing block or an
  // unobserved corner reads words it ignores: word 0 of block 0, which exists).
  const auto look = hn::RebindMask(di, active);
  const hn::Vec<decltype(di)> xs[2] = {x0, hn::Add(x0, one_i)}, ys[2] = {y0, hn::Add(y0, one_i)},
                              zs[2] = {z0, hn::Add(z0, one_i)};
  hn::Vec<decltype(di)> word[8];
  for (int i = 0; i < 8; ++i) word[i] = BlockIds(di, g, look, xs[i & 1], ys[(i >> 1) & 1], zs[(i >> 2) & 1]);
  auto ok = look;
  for (int i = 0; i < 8; ++i) {
    const auto have = hn::Gt(word[i], none);
    ok = hn::And(ok, have);
    word[i] = VoxelWord(di, have, word[i], xs[i & 1], ys[(i >> 1) & 1], zs[(i >> 2) & 1]);
  }
  hn::Vec<decltype(du)> metas[8];
  hn::Vec<D> tsdfs[8];
  for (int i = 0; i < 8; ++i) {
    hn::Vec<decltype(du)> tsdf_bits;
    GatherAdjacent(du, g.words, word[i], tsdf_bits, metas[i]);
    tsdfs[i] = hn::BitCast(d, tsdf_bits);
  }
  for (int i = 0; i < 8; ++i) {
    const int dx = i & 1, dy = (i >> 1) & 1, dz = (i >> 2) & 1;
    const auto meta = metas[i];
    ok = hn::And(ok, hn::RebindMask(di, hn::Ne(hn::And(meta, byte), hn::Zero(du))));
    const auto t = tsdfs[i];
    const auto w = hn::Mul(hn::Mul(wx[dx], wy[dy]), wz[dz]);
    r.s = hn::Add(r.s, hn::Mul(w, t));
    if (colour)
      for (int ch = 0; ch < 3; ++ch) {
        const auto value = hn::ConvertTo(d, hn::BitCast(di, hn::And(hn::ShiftRightSame(meta, 8 * ch + 8), byte)));
        r.c[ch] = hn::Add(r.c[ch], hn::Mul(w, value));
      }
    if (gradient) {
      // (s_x * w_y) * w_z, (w_x * s_y) * w_z, (w_x * w_y) * s_z with s = +1 or -1 (a sign flip, exact).
      const auto sx_wy = dx ? wy[dy] : hn::Neg(wy[dy]), wx_sy = dy ? wx[dx] : hn::Neg(wx[dx]);
      const auto wx_wy = hn::Mul(wx[dx], wy[dy]);
      r.grad[0] = hn::Add(r.grad[0], hn::Mul(t, hn::Mul(sx_wy, wz[dz])));
      r.grad[1] = hn::Add(r.grad[1], hn::Mul(t, hn::Mul(wx_sy, wz[dz])));
      r.grad[2] = hn::Add(r.grad[2], hn::Mul(t, dz ? wx_wy : hn::Neg(wx_wy)));
    }
  }
  r.ok = hn::RebindMask(d, ok);
  return r;
}

void RefineHits(const MarchGrid& g, const MarchLanes& l, bool want_colour, RefinedLanes& o) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  const int N = int(hn::Lanes(d));
  if (MarchLanes::kLanes % N != 0) return refineHitsScalar(g, l, want_colour, o);
  const auto zero = hn::Zero(d), one = hn::Set(d, 1.0f), half = hn::Set(d, 0.5f);
  const auto origin_x = hn::Set(d, g.origin[0]), origin_y = hn::Set(d, g.origin[1]), origin_z = hn::Set(d, g.origin[2]);
  for (int k = 0; k < MarchLanes::kLanes; k += N) {
    const auto hit_i = hn::Eq(hn::Load(di, l.state + k), hn::Set(di, kHit));
    if (hn::AllFalse(di, hit_i)) {
      hn::Store(hn::Zero(di), di, o.done + k);
      continue;
    }
    const auto hit = hn::RebindMask(d, hit_i);
    const auto dir_x = hn::Load(d, l.dir_x + k), dir_y = hn::Load(d, l.dir_y + k), dir_z = hn::Load(d, l.dir_z + k);
    const auto prev_z = hn::Load(d, l.prev_z + k), prev_sdf = hn::Load(d, l.prev_sdf + k);
    const auto denominator = hn::IfThenElse(hit, hn::Sub(prev_sdf, hn::Load(d, l.sdf + k)), one);
    auto zs = hn::Add(prev_z, hn::Div(hn::Mul(hn::Sub(hn::Load(d, l.z + k), prev_z), prev_sdf), denominator));
    const auto at = [&](hn::Vec<decltype(d)> zz, hn::Vec<decltype(d)> p[3]) {
      p[0] = hn::Add(origin_x, hn::Mul(dir_x, zz));
      p[1] = hn::Add(origin_y, hn::Mul(dir_y, zz));
      p[2] = hn::Add(origin_z, hn::Mul(dir_z, zz));
    };
    hn::Vec<decltype(d)> p[3];
    at(zs, p);
    const auto first = TrilinearAt(d, g, hit, p[0], p[1], p[2], want_colour, true);
    const auto dot = [&](const hn::Vec<decltype(d)> v[3]) {  // Eigen's order for a 3-vector: a0 + (a1 + a2)
      return hn::Add(hn::Mul(v[0], dir_x), hn::Add(hn::Mul(v[1], dir_y), hn::Mul(v[2], dir_z)));
    };
    const auto slope = hn::IfThenElse(first.ok, dot(first.grad), hn::Set(d, -1.0f));
    const auto dz = hn::Div(first.s, slope);
    const auto voxel_dz = hn::Load(d, l.voxel_dz + k);
    const auto newton = hn::And(first.ok, hn::And(hn::Lt(slope, zero), hn::Le(hn::Abs(dz), voxel_dz)));
    zs = hn::Sub(zs, dz);
    const auto again = hn::And(newton, hn::Gt(hn::Abs(dz), hn::Mul(half, voxel_dz)));
    if (!hn::AllFalse(d, again)) {
      at(zs, p);
      const auto second = TrilinearAt(d, g, again, p[0], p[1], p[2], false, true);
      const auto slope2 = hn::IfThenElse(second.ok, dot(second.grad), hn::Set(d, -1.0f));
      const auto dz2 = hn::Div(second.s, slope2);
      const auto apply = hn::And(second.ok, hn::And(hn::Lt(slope2, zero), hn::Le(hn::Abs(dz2), voxel_dz)));
      zs = hn::IfThenElse(apply, hn::Sub(zs, dz2), zs);
    }
    hn::Store(zs, d, o.zs + k);
    hn::Store(first.c[0], d, o.r + k);
    hn::Store(first.c[1], d, o.g + k);
    hn::Store(first.c[2], d, o.b + k);
    hn::Store(hn::IfThenElseZero(hn::RebindMask(di, newton), hn::Set(di, 1)), di, o.done + k);
  }
}

}  // namespace HWY_NAMESPACE
}  // namespace rgbdslam::raycast_kernels
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace rgbdslam::raycast_kernels {
HWY_EXPORT(TargetName);
HWY_EXPORT(MarchStep);
HWY_EXPORT(RefineHits);

void marchStep(const MarchGrid& g, MarchLanes& l) {
  if (simd::scalar()) return marchStepScalar(g, l);
  HWY_DYNAMIC_DISPATCH(MarchStep)(g, l);
}

void refineHits(const MarchGrid& g, const MarchLanes& l, bool want_colour, RefinedLanes& o) {
  if (simd::scalar()) return refineHitsScalar(g, l, want_colour, o);
  HWY_DYNAMIC_DISPATCH(RefineHits)(g, l, want_colour, o);
}

std::string target() { return simd::scalar() ? "scalar" : HWY_DYNAMIC_DISPATCH(TargetName)(); }

namespace {
const simd::KernelRegistration kRaycast("mapping.raycast_march", &target);
}  // namespace
}  // namespace rgbdslam::raycast_kernels
#endif  // HWY_ONCE
