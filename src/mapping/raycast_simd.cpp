// Highway version of raycast_kernels.h's march step. Compiled with -ffp-contract=off (src/mapping/CMakeLists.txt)
// and the scalar operation order, so every lane takes the scalar step's samples bit for bit.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "mapping/raycast_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include "mapping/raycast_kernels.h"
#include "rgbdslam/core/simd.h"

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::raycast_kernels {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

const char* TargetName() { return hwy::TargetName(HWY_TARGET); }

void MarchStep(const MarchGrid& g, MarchLanes& l) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  const hn::RebindToUnsigned<decltype(d)> du;
  const int N = int(hn::Lanes(d));
  if (MarchLanes::kLanes % N != 0) return marchStepScalar(g, l);
  const auto on = hn::Set(di, kOn), hit = hn::Set(di, kHit), miss = hn::Set(di, kMiss), behind = hn::Set(di, kBehind);
  const auto zero = hn::Zero(d), half = hn::Set(d, 0.5f), minus_one = hn::Set(d, -1.0f);
  const auto ox = hn::Set(di, g.ox), oy = hn::Set(di, g.oy), oz = hn::Set(di, g.oz);
  const auto nx = hn::Set(du, g.nx), ny = hn::Set(du, g.ny), nz = hn::Set(du, g.nz);
  const auto seven = hn::Set(di, 7), one_i = hn::Set(di, 1), none = hn::Set(di, -1);
  const auto origin_x = hn::Set(d, g.origin[0]), origin_y = hn::Set(d, g.origin[1]), origin_z = hn::Set(d, g.origin[2]);
  const auto max_steps = hn::Set(di, kMaxSteps);
  const auto words_per_block = hn::Set(di, kWordsPerBlock);
  const auto byte = hn::Set(du, 0xFFu);
  // fastFloor: truncation, minus one where that rounded up (negative non-integers).
  const auto floor_i = [&](hn::Vec<decltype(d)> x) {
    const auto i = hn::ConvertTo(di, x);
    return hn::Add(i, hn::VecFromMask(di, hn::RebindMask(di, hn::Lt(x, hn::ConvertTo(d, i)))));  // + -1
  };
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
    const auto gx = hn::Add(origin_x, hn::Mul(hn::Load(d, l.dir_x + k), z));
    const auto gy = hn::Add(origin_y, hn::Mul(hn::Load(d, l.dir_y + k), z));
    const auto gz = hn::Add(origin_z, hn::Mul(hn::Load(d, l.dir_z + k), z));
    const auto x = floor_i(hn::Add(gx, half)), y = floor_i(hn::Add(gy, half)), zi = floor_i(hn::Add(gz, half));
    const auto bx = hn::BitCast(du, hn::Sub(hn::ShiftRight<3>(x), ox));
    const auto by = hn::BitCast(du, hn::Sub(hn::ShiftRight<3>(y), oy));
    const auto bz = hn::BitCast(du, hn::Sub(hn::ShiftRight<3>(zi), oz));
    const auto in_grid = hn::RebindMask(di, hn::And(hn::And(hn::Lt(bx, nx), hn::Lt(by, ny)), hn::Lt(bz, nz)));
    const auto cell = hn::BitCast(di, hn::Add(hn::Mul(hn::Add(hn::Mul(bz, ny), by), nx), bx));
    const auto look = hn::And(active, in_grid);
    // Lanes not looking read cell 0 and word 0 (both exist) and ignore them.
    const auto id = hn::IfThenElse(look, hn::GatherIndex(di, g.ids, hn::IfThenElseZero(look, cell)), none);
    const auto allocated = hn::And(look, hn::Gt(id, none));
    const auto voxel = hn::Add(hn::ShiftLeft<3>(hn::Add(hn::ShiftLeft<3>(hn::And(zi, seven)), hn::And(y, seven))),
                               hn::And(x, seven));
    const auto word = hn::Add(hn::Mul(id, words_per_block), hn::ShiftLeft<1>(voxel));
    const auto safe_word = hn::IfThenElseZero(allocated, word);
    const auto* words_i = reinterpret_cast<const std::int32_t*>(g.words);
    const auto meta = hn::BitCast(du, hn::IfThenElseZero(allocated, hn::GatherIndex(di, words_i + 1, safe_word)));
    const auto observed = hn::And(allocated, hn::RebindMask(di, hn::Ne(hn::And(meta, byte), hn::Zero(du))));
    const auto sdf = hn::BitCast(d, hn::IfThenElseZero(observed, hn::GatherIndex(di, words_i, safe_word)));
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
}

}  // namespace HWY_NAMESPACE
}  // namespace rgbdslam::raycast_kernels
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace rgbdslam::raycast_kernels {
HWY_EXPORT(TargetName);
HWY_EXPORT(MarchStep);

void marchStep(const MarchGrid& g, MarchLanes& l) {
  if (simd::scalar()) return marchStepScalar(g, l);
  HWY_DYNAMIC_DISPATCH(MarchStep)(g, l);
}

std::string target() { return simd::scalar() ? "scalar" : HWY_DYNAMIC_DISPATCH(TargetName)(); }

namespace {
const simd::KernelRegistration kRaycast("mapping.raycast_march", &target);
}  // namespace
}  // namespace rgbdslam::raycast_kernels
#endif  // HWY_ONCE
