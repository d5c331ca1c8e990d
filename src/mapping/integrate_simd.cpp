// Highway version of integrate_kernels.h. Compiled with -ffp-contract=off (src/mapping/CMakeLists.txt) and the
// scalar operation order, so the voxels come out bit-identical to the scalar kernel's.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "mapping/integrate_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include "core/gather-inl.h"

#include <limits>

#include "mapping/integrate_kernels.h"
#include "rgbdslam/core/simd.h"

HWY_BEFORE_NAMESPACE();
namespace rgbdslam::integrate_kernels {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;
using simd_gather::HWY_NAMESPACE::Gather;
using simd_gather::HWY_NAMESPACE::GatherBytes;

const char* TargetName() { return hwy::TargetName(HWY_TARGET); }

// A voxel is 8 bytes: the float TSDF, then weight, r, g, b. Lanes hold consecutive voxels of the block (one or
// more x-rows), read and written as two interleaved 32-bit words: the TSDF bits and weight | r << 8 | ...
void IntegrateBlock(Voxel* HWY_RESTRICT voxels, const BlockInCamera& b, const FrameView& f, Voxel* HWY_RESTRICT twin) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  const hn::RebindToUnsigned<decltype(d)> du;
  const int N = int(hn::Lanes(d));
  if (N < 4 || kBlockVoxels % N != 0) return integrateBlockScalar(voxels, b, f, twin);
  const auto zero = hn::Zero(d), one = hn::Set(d, 1.0f), half = hn::Set(d, 0.5f);
  const auto fx = hn::Set(d, f.fx), fy = hn::Set(d, f.fy), cx = hn::Set(d, f.cx), cy = hn::Set(d, f.cy);
  const auto wf = hn::Set(d, float(f.w)), hf = hn::Set(d, float(f.h));
  const auto min_d = hn::Set(d, f.min_depth), max_d = hn::Set(d, f.max_depth);
  const auto neg_mu = hn::Set(d, -f.mu), inv_mu = hn::Set(d, f.inv_mu);
  const auto wi = hn::Set(di, f.w);
  const auto max_weight = hn::Set(di, f.max_weight);
  const auto byte = hn::Set(du, 0xFFu);
  const bool colour = f.colour != nullptr;
  const auto* colour_bytes = reinterpret_cast<const std::uint8_t*>(f.colour);
  // A colour is read as the 32-bit word at its first byte; the last pixel's word would end past the image, so
  // it is read one byte early and shifted.
  const int last_pixel = f.w * f.h - 1;
  const auto last = hn::Set(di, last_pixel);
  auto* words = reinterpret_cast<std::uint32_t*>(voxels);
  auto* twin_words = reinterpret_cast<std::uint32_t*>(twin);
  const auto lane = hn::Iota(di, 0);
  const auto nan = hn::Set(d, std::numeric_limits<float>::quiet_NaN());
  // Two passes over the block's vectors: every voxel's projection and depth read, then every update. The depth
  // gathers of all the block's vectors are then independent of each other and wait together, instead of each
  // behind the previous vector's update (the same values, so the same bits; as the ray cast's march step).
  HWY_ALIGN std::int32_t pixels[kBlockVoxels];
  HWY_ALIGN float depths[kBlockVoxels], zs[kBlockVoxels];
  HWY_ALIGN std::int32_t insides[kBlockVoxels / 4];  // 1 where a vector has a lane inside the image (N >= 4)
  for (int i0 = 0; i0 < kBlockVoxels; i0 += N) {
    const auto index = hn::Add(lane, hn::Set(di, i0));
    const auto xf = hn::ConvertTo(d, hn::And(index, hn::Set(di, 7)));
    const auto yf = hn::ConvertTo(d, hn::And(hn::ShiftRight<3>(index), hn::Set(di, 7)));
    const auto zf = hn::ConvertTo(d, hn::ShiftRight<6>(index));
    const auto coord = [&](int c) {
      const auto row = hn::Add(hn::Add(hn::Set(d, b.origin[c]), hn::Mul(hn::Set(d, b.step_z[c]), zf)),
                               hn::Mul(hn::Set(d, b.step_y[c]), yf));
      return hn::Add(row, hn::Mul(hn::Set(d, b.step_x[c]), xf));
    };
    const auto X = coord(0), Y = coord(1), Z = coord(2);
    const auto in_front = hn::Gt(Z, zero);
    const auto inv_z = hn::Div(one, hn::IfThenElse(in_front, Z, one));
    const auto fu = hn::Add(hn::Add(hn::Mul(hn::Mul(fx, X), inv_z), cx), half);
    const auto fv = hn::Add(hn::Add(hn::Mul(hn::Mul(fy, Y), inv_z), cy), half);
    auto inside = hn::And(in_front, hn::And(hn::And(hn::Ge(fu, zero), hn::Ge(fv, zero)), hn::And(hn::Lt(fu, wf), hn::Lt(fv, hf))));
    insides[i0 / N] = hn::AllFalse(d, inside) ? 0 : 1;
    const auto inside_i = hn::RebindMask(di, inside);
    const auto pixel = hn::IfThenElseZero(
        inside_i, hn::Add(hn::Mul(hn::ConvertTo(di, hn::IfThenElseZero(inside, fv)), wi),
                          hn::ConvertTo(di, hn::IfThenElseZero(inside, fu))));
    // Lanes outside read pixel 0 and keep NaN as their depth, which fails every test below.
    hn::Store(pixel, di, pixels + i0);
    hn::Store(hn::IfThenElse(inside, Gather(d, f.depth, pixel), nan), d, depths + i0);
    hn::Store(Z, d, zs + i0);
  }
  for (int i0 = 0; i0 < kBlockVoxels; i0 += N) {
    if (!insides[i0 / N]) continue;
    const auto pixel = hn::Load(di, pixels + i0);
    const auto depth = hn::Load(d, depths + i0);
    const auto Z = hn::Load(d, zs + i0);
    const auto eta = hn::Sub(depth, Z);
    const auto update = hn::And(hn::And(hn::Ge(depth, min_d), hn::Le(depth, max_d)), hn::Ge(eta, neg_mu));
    if (hn::AllFalse(d, update)) continue;
    const auto sdf = hn::Min(one, hn::Mul(eta, inv_mu));
    const auto update_i = hn::RebindMask(di, update);
    const auto update_u = hn::RebindMask(du, update);
    hn::Vec<decltype(du)> word = hn::Zero(du);
    if (colour) {
      const auto at_last = hn::And(update_i, hn::Eq(pixel, last));
      const auto offset = hn::Sub(hn::Mul(hn::IfThenElseZero(update_i, pixel), hn::Set(di, 3)),
                                  hn::IfThenElseZero(at_last, hn::Set(di, 1)));
      word = hn::BitCast(du, GatherBytes(di, reinterpret_cast<const std::int32_t*>(colour_bytes), offset));
      word = hn::IfThenElse(hn::RebindMask(du, at_last), hn::ShiftRight<8>(word), word);
    }
    // The measured colour's channels as floats, shared by both volumes' averages.
    hn::Vec<decltype(d)> seen[3] = {zero, zero, zero};
    if (colour)
      for (int c = 0; c < 3; ++c) seen[c] = hn::ConvertTo(d, hn::BitCast(di, hn::And(hn::ShiftRightSame(word, 8 * c), byte)));
    // The running average of one volume's lanes from the shared measurement (sdf, colour channels).
    const auto fuse = [&](std::uint32_t* HWY_RESTRICT block_words) {
      hn::Vec<decltype(du)> tsdf_bits, meta;
      hn::LoadInterleaved2(du, block_words + 2 * i0, tsdf_bits, meta);
      const auto tsdf = hn::BitCast(d, tsdf_bits);
      const auto weight_i = hn::BitCast(di, hn::And(meta, byte));
      const auto weight = hn::ConvertTo(d, weight_i);
      const auto inv_new = hn::Div(one, hn::ConvertTo(d, hn::Add(weight_i, hn::Set(di, 1))));
      const auto new_tsdf = hn::Mul(hn::Add(hn::Mul(tsdf, weight), sdf), inv_new);
      auto new_meta = hn::BitCast(du, hn::Min(hn::Add(weight_i, hn::Set(di, 1)), max_weight));
      if (colour) {
        for (int c = 0; c < 3; ++c) {
          const int shift = 8 * c;
          const auto stored = hn::ConvertTo(d, hn::BitCast(di, hn::And(hn::ShiftRightSame(meta, shift + 8), byte)));
          const auto mixed = hn::Add(hn::Mul(hn::Add(hn::Mul(stored, weight), seen[c]), inv_new), half);
          const auto value = hn::And(hn::BitCast(du, hn::ConvertTo(di, mixed)), byte);
          new_meta = hn::Or(new_meta, hn::ShiftLeftSame(value, shift + 8));
        }
      } else {
        new_meta = hn::Or(new_meta, hn::And(meta, hn::Set(du, 0xFFFFFF00u)));
      }
      hn::StoreInterleaved2(hn::IfThenElse(update_u, hn::BitCast(du, new_tsdf), tsdf_bits),
                            hn::IfThenElse(update_u, new_meta, meta), du, block_words + 2 * i0);
    };
    fuse(words);
    if (twin_words) fuse(twin_words);
  }
}

// Lanes hold consecutive rays of the row; the operations are allocationRayScalar's, in its order.
void AllocationSamples(const AllocationRow& a, AllocationSamples& out) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  const int N = int(hn::Lanes(d));
  const int rays = a.rays();
  out.resize(rays, (rays + N - 1) / N * N, a.band_samples);  // whole vectors: every store stays inside
  const auto lane = hn::Iota(di, 0);
  const auto last_u = hn::Set(di, a.w - 1);
  const auto min_d = hn::Set(d, a.min_depth), max_d = hn::Set(d, a.max_depth);
  const auto cx = hn::Set(d, a.cx), fx = hn::Set(d, a.fx);
  const float y_over_d = (float(a.v) - a.cy) / a.fy;  // the scalar's first product, the same for the whole row
  const auto y_ray = hn::Set(d, y_over_d), inv_block = hn::Set(d, a.inv_block);
  hn::Vec<decltype(d)> R[3][3], t[3];
  for (int r = 0; r < 3; ++r) {
    t[r] = hn::Set(d, a.t[r]);
    for (int c = 0; c < 3; ++c) R[r][c] = hn::Set(d, a.R[r][c]);
  }
  std::int32_t* block[3] = {out.x.data(), out.y.data(), out.z.data()};
  for (int j0 = 0; j0 < rays; j0 += N) {
    const auto j = hn::Add(lane, hn::Set(di, j0));
    const auto in_row = hn::Lt(j, hn::Set(di, rays));
    const auto u = hn::Min(hn::Mul(j, hn::Set(di, a.stride)), last_u);
    const auto depth = Gather(d, a.depth, u);
    const auto valid = hn::And(hn::RebindMask(d, in_row), hn::And(hn::Ge(depth, min_d), hn::Le(depth, max_d)));
    const auto valid_i = hn::RebindMask(di, valid);
    // 0 / 1 per ray, narrowed to bytes lane by lane (rays is small: a row of pixels)
    alignas(64) std::int32_t flags[HWY_MAX_BYTES / 4];
    hn::Store(hn::IfThenElseZero(valid_i, hn::Set(di, 1)), di, flags);
    for (int k = 0; k < N && j0 + k < out.padded; ++k) out.valid[j0 + k] = std::uint8_t(flags[k]);
    if (hn::AllFalse(d, valid)) continue;
    const auto depth_or_one = hn::IfThenElse(valid, depth, hn::Set(d, 1.0f));  // no NaN from invalid lanes
    const auto px = hn::Mul(hn::Div(hn::Sub(hn::ConvertTo(d, u), cx), fx), depth_or_one);
    const auto py = hn::Mul(y_ray, depth_or_one), pz = depth_or_one;
    const auto norm = hn::Sqrt(hn::Add(hn::Mul(px, px), hn::Add(hn::Mul(py, py), hn::Mul(pz, pz))));
    const auto ux = hn::Div(px, norm), uy = hn::Div(py, norm), uz = hn::Div(pz, norm);
    hn::Vec<decltype(d)> dir[3], p[3];
    for (int c = 0; c < 3; ++c) {
      dir[c] = hn::Add(hn::Mul(R[c][0], ux), hn::Add(hn::Mul(R[c][1], uy), hn::Mul(R[c][2], uz)));
      p[c] = hn::Add(hn::Add(hn::Mul(R[c][0], px), hn::Add(hn::Mul(R[c][1], py), hn::Mul(R[c][2], pz))), t[c]);
    }
    for (int k = 0; k < a.band_samples; ++k) {
      const auto s = hn::Set(d, -a.mu + a.band_step * float(k));
      for (int c = 0; c < 3; ++c) {
        const auto q = hn::Mul(hn::Add(p[c], hn::Mul(dir[c], s)), inv_block);
        hn::StoreU(hn::ConvertTo(di, hn::Floor(q)), di, block[c] + std::size_t(k) * out.padded + j0);
      }
    }
  }
  // fresh: each vector against the one a ray before it (the first vector's first ray has none: scalar).
  const hn::RebindToUnsigned<decltype(d)> du;
  const hn::Rebind<std::uint8_t, decltype(di)> d8;
  const int layers = std::min(a.band_samples, 32);
  const auto always = hn::Set(du, kAlwaysFresh);
  for (int j0 = N; j0 < rays; j0 += N) {
    const auto valid = hn::Ne(hn::PromoteTo(di, hn::LoadU(d8, out.valid.data() + j0)), hn::Zero(di));
    const auto prev_valid = hn::Ne(hn::PromoteTo(di, hn::LoadU(d8, out.valid.data() + j0 - 1)), hn::Zero(di));
    auto bits = a.band_samples > 32 ? always : hn::Zero(du);
    for (int k = 0; k < layers; ++k) {
      const std::size_t at = std::size_t(k) * out.padded + std::size_t(j0);
      auto differs = hn::Zero(di);
      for (int c = 0; c < 3; ++c)
        differs = hn::Or(differs, hn::Xor(hn::LoadU(di, block[c] + at), hn::LoadU(di, block[c] + at - 1)));
      bits = hn::Or(bits, hn::IfThenElseZero(hn::RebindMask(du, hn::Ne(differs, hn::Zero(di))),
                                             hn::Set(du, std::uint32_t(1) << k)));
    }
    bits = hn::IfThenElse(hn::RebindMask(du, prev_valid), bits, always);
    hn::StoreU(hn::IfThenElseZero(hn::RebindMask(du, valid), bits), du, out.fresh.data() + j0);
  }
  freshSamplesScalar(a.band_samples, out, 0, std::min(N, rays));  // ray 0 has no predecessor
}

}  // namespace HWY_NAMESPACE
}  // namespace rgbdslam::integrate_kernels
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace rgbdslam::integrate_kernels {
HWY_EXPORT(TargetName);
HWY_EXPORT(IntegrateBlock);
HWY_EXPORT(AllocationSamples);

void integrateBlock(Voxel* voxels, const BlockInCamera& b, const FrameView& f, Voxel* twin) {
  if (simd::scalar()) return integrateBlockScalar(voxels, b, f, twin);
  HWY_DYNAMIC_DISPATCH(IntegrateBlock)(voxels, b, f, twin);
}

void allocationSamples(const AllocationRow& a, AllocationSamples& out) {
  const int rays = a.rays();
  if (simd::scalar()) {
    out.resize(rays, rays, a.band_samples);
    for (int j = 0; j < rays; ++j) allocationRayScalar(a, j, out);
    freshSamplesScalar(a.band_samples, out);
    return;
  }
  HWY_DYNAMIC_DISPATCH(AllocationSamples)(a, out);  // sizes `out` for its vector length
}

std::string target() { return simd::scalar() ? "scalar" : HWY_DYNAMIC_DISPATCH(TargetName)(); }

namespace {
const simd::KernelRegistration kIntegrate("mapping.integrate", &target);
}  // namespace
}  // namespace rgbdslam::integrate_kernels
#endif  // HWY_ONCE
