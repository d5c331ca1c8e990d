#include "rgbdslam/odometry/features.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "rgbdslam/core/error.h"
#include "rgbdslam/core/parallel.h"

namespace rgbdslam {

void validate(const FeatureOptions& o) {
  if (o.detector != "orb" && o.detector != "sift")
    fail("features.detector: unknown detector '{}' (known: orb, sift)", o.detector);
  if (o.max_features < 10) fail("features.max_features must be >= 10 (got {})", o.max_features);
  if (!(o.ratio > 0.0 && o.ratio <= 1.0)) fail("features.ratio must be in (0, 1] (got {})", o.ratio);
  if (o.ransac_iterations < 1) fail("features.ransac_iterations must be >= 1 (got {})", o.ransac_iterations);
  if (!(o.inlier_threshold > 0.0)) fail("features.inlier_threshold must be > 0 (got {})", o.inlier_threshold);
  if (o.min_inliers < 3) fail("features.min_inliers must be >= 3 (got {})", o.min_inliers);
  if (!(o.min_depth >= 0.0 && o.max_depth > o.min_depth))
    fail("features: need 0 <= min_depth < max_depth (got {}, {})", o.min_depth, o.max_depth);
}

FeatureFrame extractFeatures(const RgbdFrame& frame, const PinholeCamera& camera, const FeatureOptions& options) {
  FeatureFrame out;
  if (frame.colour.empty() || frame.depth.empty()) return out;
  const cv::Mat rgb(frame.colour.height(), frame.colour.width(), CV_8UC3,
                    const_cast<Rgb8*>(frame.colour.data()));  // read-only view, Rgb8 is 3 packed bytes
  cv::Mat grey;
  cv::cvtColor(rgb, grey, cv::COLOR_RGB2GRAY);
  cv::Ptr<cv::Feature2D> detector;
  if (options.detector == "sift")
    detector = cv::SIFT::create(options.max_features);
  else  // FAST threshold 7 instead of 20: texture-poor scenes (fr3/cabinet) otherwise give a few dozen corners
    detector = cv::ORB::create(options.max_features, 1.2f, 8, 31, 0, 2, cv::ORB::HARRIS_SCORE, 31, 7);
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  detector->detectAndCompute(grey, cv::noArray(), keypoints, descriptors);
  out.detected = keypoints.size();
  const DepthImage& depth = frame.depth;
  std::vector<int> keep;
  const bool raw_colour = !camera.distortion.isZero();
  for (std::size_t i = 0; i < keypoints.size(); ++i) {
    if (raw_colour) {  // keypoint found in the distorted colour image: move it to the ideal (depth) image
      const Eigen::Vector2d ideal = camera.undistortPixel({keypoints[i].pt.x, keypoints[i].pt.y});
      keypoints[i].pt = cv::Point2f(float(ideal.x()), float(ideal.y()));
    }
    const int u = int(std::floor(keypoints[i].pt.x + 0.5f)), v = int(std::floor(keypoints[i].pt.y + 0.5f));
    if (!depth.inside(u, v)) continue;
    const float z = depth(u, v);
    if (!validDepth(z) || z < options.min_depth || z > options.max_depth) continue;
    // Keypoints sit on texture and often on depth edges, where the pixel's depth may belong to either side:
    // keep only those whose 3x3 neighbourhood agrees (within 3 %), so no point is back-projected into the gap.
    bool consistent = true;
    for (int dv = -1; dv <= 1 && consistent; ++dv)
      for (int du = -1; du <= 1; ++du) {
        if (!depth.inside(u + du, v + dv)) continue;
        const float zn = depth(u + du, v + dv);
        if (!validDepth(zn) || std::abs(zn - z) > 0.03f * z) {
          consistent = false;
          break;
        }
      }
    if (!consistent) continue;
    const double x = (keypoints[i].pt.x - camera.cx) / camera.fx, y = (keypoints[i].pt.y - camera.cy) / camera.fy;
    out.pixels.emplace_back(keypoints[i].pt.x, keypoints[i].pt.y);
    out.points.emplace_back(x * z, y * z, z);
    keep.push_back(int(i));
  }
  out.descriptors.create(int(keep.size()), descriptors.cols, descriptors.type());
  for (std::size_t k = 0; k < keep.size(); ++k) descriptors.row(keep[k]).copyTo(out.descriptors.row(int(k)));
  return out;
}

namespace {

/// False when either set has fewer than two descriptors (no ratio test, nothing to match); throws when the two
/// hold descriptors of different kinds.
bool matchable(const FeatureFrame& current, const FeatureFrame& reference) {
  if (current.size() < 2 || reference.size() < 2) return false;
  if (current.descriptors.type() != reference.descriptors.type() ||
      current.descriptors.cols != reference.descriptors.cols)
    fail("matchFeatures: descriptors of different kinds (detector changed between frames?)");
  return true;
}

/// Hamming distances of one binary descriptor (`words` 64-bit words) to `count` packed others. Built twice
/// (GCC / clang function multi-versioning): with the popcnt instruction where the CPU has it (every x86-64 CPU
/// since ~2008) and with the portable bit count elsewhere; the loader picks one (ifunc). Not under
/// ThreadSanitizer: its resolver runs while the loader relocates, before TSan's runtime is up, and crashed every
/// test binary that links the features at start-up (the `tsan` preset, which defines RGBDSLAM_TSAN).
#if defined(__x86_64__) && defined(__GNUC__) && defined(__linux__) && !defined(RGBDSLAM_TSAN)
[[gnu::target_clones("popcnt", "default")]]
#endif
void hammingRow(const std::uint64_t* query, const std::uint64_t* others, int count, int words, std::uint16_t* out) {
  if (words == 4) {  // ORB's 256 bits: the query in registers, the loop unrolled
    const std::uint64_t q0 = query[0], q1 = query[1], q2 = query[2], q3 = query[3];
    for (int j = 0; j < count; ++j) {
      const std::uint64_t* o = others + std::size_t(j) * 4;
      out[j] = static_cast<std::uint16_t>(__builtin_popcountll(q0 ^ o[0]) + __builtin_popcountll(q1 ^ o[1]) +
                                          __builtin_popcountll(q2 ^ o[2]) + __builtin_popcountll(q3 ^ o[3]));
    }
    return;
  }
  for (int j = 0; j < count; ++j) {
    const std::uint64_t* other = others + std::size_t(j) * words;
    int d = 0;
    for (int w = 0; w < words; ++w) d += __builtin_popcountll(query[w] ^ other[w]);
    out[j] = static_cast<std::uint16_t>(d);
  }
}

/// The descriptors of a binary (CV_8U) matrix as packed 64-bit words, zero-padded to whole words (padding adds
/// nothing to a Hamming distance).
std::vector<std::uint64_t> packedWords(const cv::Mat& descriptors, int words) {
  std::vector<std::uint64_t> packed(std::size_t(descriptors.rows) * words, 0);
  for (int i = 0; i < descriptors.rows; ++i)
    std::memcpy(packed.data() + std::size_t(i) * words, descriptors.ptr<std::uint8_t>(i), std::size_t(descriptors.cols));
  return packed;
}

/// Matching of binary descriptors: the current x reference Hamming distances a block of current rows at a time
/// (TBB over the blocks), each row scanned while it is in cache for its nearest two references, and each
/// block's least distance per reference merged into every reference's nearest current descriptor. The same
/// matches as matchFeaturesBruteForce (OpenCV's BFMatcher knnMatch + match), bit for bit: on equal distances
/// the lower index comes first, as in OpenCV's batchDistance (rows ascend within a block, blocks merge in
/// order, a later one only on a strictly smaller distance). No whole matrix is kept (two sets of ~1700 ORB
/// descriptors: 6 MB written and read twice), and the forward scan no longer runs on one thread after it:
/// ~8-10 -> a few ms per recovered frame on an AMD EPYC, 2 cores (issue 13: the cost of a recovered frame).
std::vector<FeatureMatch> matchBinaryFeatures(const FeatureFrame& current, const FeatureFrame& reference,
                                              const FeatureOptions& options) {
  const int nq = current.size(), nr = reference.size();
  const int words = (current.descriptors.cols + 7) / 8;
  const std::vector<std::uint64_t> q = packedWords(current.descriptors, words), r = packedWords(reference.descriptors, words);
  constexpr std::uint16_t kNone = std::numeric_limits<std::uint16_t>::max();  // above every distance (<= 2048)
  struct Nearest {
    int best = -1, first = std::numeric_limits<int>::max(), second = std::numeric_limits<int>::max();
  };
  std::vector<Nearest> forward(nq);
  constexpr int kRows = 32;
  const int blocks = (nq + kRows - 1) / kRows;
  // Per block and reference j: the least distance from the block's rows and the lowest row with it.
  std::vector<std::uint16_t> column_least(options.cross_check ? std::size_t(blocks) * nr : 0, kNone);
  std::vector<int> column_row(column_least.size(), -1);
  parallelFor(0, blocks, [&](int b) {
    std::vector<std::uint16_t> row(nr);
    std::uint16_t* least = options.cross_check ? column_least.data() + std::size_t(b) * nr : nullptr;
    int* least_row = options.cross_check ? column_row.data() + std::size_t(b) * nr : nullptr;
    for (int i = b * kRows, end = std::min(nq, i + kRows); i < end; ++i) {
      hammingRow(q.data() + std::size_t(i) * words, r.data(), nr, words, row.data());
      Nearest n;
      for (int j = 0; j < nr; ++j) {
        const int d = row[j];
        if (d < n.first) {
          n.second = n.first;
          n.first = d;
          n.best = j;
        } else if (d < n.second) {
          n.second = d;
        }
        if (least && row[j] < least[j]) least[j] = row[j], least_row[j] = i;
      }
      forward[std::size_t(i)] = n;
    }
  });
  std::vector<int> backward_best;
  if (options.cross_check) {
    backward_best.assign(nr, -1);
    std::vector<std::uint16_t> least(nr, kNone);
    for (int b = 0; b < blocks; ++b) {
      const std::uint16_t* block_least = column_least.data() + std::size_t(b) * nr;
      const int* block_row = column_row.data() + std::size_t(b) * nr;
      for (int j = 0; j < nr; ++j)
        if (block_least[j] < least[j]) least[j] = block_least[j], backward_best[j] = block_row[j];
    }
  }
  std::vector<FeatureMatch> matches;
  for (int i = 0; i < nq; ++i) {
    const Nearest& n = forward[std::size_t(i)];
    if (n.best < 0) continue;
    if (options.ratio < 1.0 && double(n.first) >= options.ratio * double(n.second)) continue;
    if (options.cross_check && backward_best[n.best] != i) continue;
    matches.push_back({i, n.best});
  }
  return matches;
}

}  // namespace

std::vector<FeatureMatch> matchFeaturesBruteForce(const FeatureFrame& current, const FeatureFrame& reference,
                                                  const FeatureOptions& options) {
  std::vector<FeatureMatch> matches;
  if (!matchable(current, reference)) return matches;
  const int norm = current.descriptors.type() == CV_8U ? cv::NORM_HAMMING : cv::NORM_L2;
  cv::BFMatcher matcher(norm);
  std::vector<std::vector<cv::DMatch>> forward;
  matcher.knnMatch(current.descriptors, reference.descriptors, forward, 2);
  std::vector<int> backward_best;
  if (options.cross_check) {
    std::vector<cv::DMatch> backward;
    matcher.match(reference.descriptors, current.descriptors, backward);
    backward_best.assign(reference.size(), -1);
    for (const auto& m : backward) backward_best[m.queryIdx] = m.trainIdx;
  }
  for (const auto& knn : forward) {
    if (knn.empty()) continue;
    const cv::DMatch& best = knn[0];
    if (knn.size() > 1 && options.ratio < 1.0 && best.distance >= options.ratio * knn[1].distance) continue;
    if (options.cross_check && backward_best[best.trainIdx] != best.queryIdx) continue;
    matches.push_back({best.queryIdx, best.trainIdx});
  }
  return matches;
}

std::vector<FeatureMatch> matchFeatures(const FeatureFrame& current, const FeatureFrame& reference,
                                        const FeatureOptions& options) {
  if (!matchable(current, reference)) return {};
  // Binary descriptors (ORB) up to 2048 bits: the Hamming matrix; anything else (SIFT's floats): OpenCV.
  if (current.descriptors.type() == CV_8U && current.descriptors.cols <= 256)
    return matchBinaryFeatures(current, reference, options);
  return matchFeaturesBruteForce(current, reference, options);
}

bool hornAlign(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
               Eigen::Isometry3d& T_dst_src, const std::vector<double>& weights) {
  const std::size_t n = src.size();
  if (n < 3 || dst.size() != n || (!weights.empty() && weights.size() != n)) return false;
  double wsum = 0;
  Eigen::Vector3d cs = Eigen::Vector3d::Zero(), cd = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    wsum += w;
    cs += w * src[i];
    cd += w * dst[i];
  }
  if (!(wsum > 0.0)) return false;
  cs /= wsum;
  cd /= wsum;
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero(), scatter = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    const Eigen::Vector3d a = src[i] - cs;
    S += w * a * (dst[i] - cd).transpose();  // S(a, b) = sum w src'_a dst'_b  (Horn's S_ab)
    scatter += w * a * a.transpose();
  }
  // Collinear (or coincident) source points leave the rotation about their line undetermined.
  const Eigen::Vector3d spread = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(scatter / wsum).eigenvalues();
  if (!(spread(1) > 1e-12)) return false;
  // Horn's Eq. (Sect. 4.A): N is symmetric, its top eigenvector is the unit quaternion (w, x, y, z) of R.
  Eigen::Matrix4d N;
  const double Sxx = S(0, 0), Sxy = S(0, 1), Sxz = S(0, 2), Syx = S(1, 0), Syy = S(1, 1), Syz = S(1, 2),
               Szx = S(2, 0), Szy = S(2, 1), Szz = S(2, 2);
  N << Sxx + Syy + Szz, Syz - Szy, Szx - Sxz, Sxy - Syx,  //
      Syz - Szy, Sxx - Syy - Szz, Sxy + Syx, Szx + Sxz,    //
      Szx - Sxz, Sxy + Syx, -Sxx + Syy - Szz, Syz + Szy,   //
      Sxy - Syx, Szx + Sxz, Syz + Szy, -Sxx - Syy + Szz;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(N);
  const Eigen::Vector4d q = eig.eigenvectors().col(3);  // eigenvalues ascending
  Eigen::Quaterniond rotation(q(0), q(1), q(2), q(3));
  rotation.normalize();
  if (!rotation.coeffs().allFinite()) return false;
  T_dst_src.setIdentity();
  T_dst_src.linear() = rotation.toRotationMatrix();
  T_dst_src.translation() = cd - T_dst_src.linear() * cs;
  return true;
}

namespace {

/// Inliers of T and the MSAC cost sum min(e^2, t^2) (Torr & Zisserman 2000, Eq. 9).
double msacScore(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                 const Eigen::Isometry3d& T, double threshold, std::vector<int>* inliers) {
  const double t2 = threshold * threshold;
  double cost = 0;
  if (inliers) inliers->clear();
  for (std::size_t i = 0; i < src.size(); ++i) {
    const double e2 = (T * src[i] - dst[i]).squaredNorm();
    if (e2 < t2) {
      cost += e2;
      if (inliers) inliers->push_back(int(i));
    } else {
      cost += t2;
    }
  }
  return cost;
}

}  // namespace

RansacResult ransacRigid(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                         const FeatureOptions& options) {
  RansacResult result;
  const int n = int(src.size());
  if (dst.size() != src.size()) fail("ransacRigid: {} source but {} target points", src.size(), dst.size());
  if (n < std::max(3, options.min_inliers)) {
    result.failure = fmt::format("{} point pairs, need {}", n, std::max(3, options.min_inliers));
    return result;
  }
  const double t = options.inlier_threshold;
  std::mt19937_64 rng(options.seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  double best_cost = std::numeric_limits<double>::infinity();
  Eigen::Isometry3d best = Eigen::Isometry3d::Identity();
  int best_inliers = 0;
  long needed = options.ransac_iterations;
  std::vector<int> inliers;
  for (int it = 0; it < options.ransac_iterations && it < needed; ++it) {
    ++result.iterations;
    int s[3];
    s[0] = pick(rng);
    do s[1] = pick(rng);
    while (s[1] == s[0]);
    do s[2] = pick(rng);
    while (s[2] == s[0] || s[2] == s[1]);
    // Rigid motions preserve distances: a sample whose pairwise distances disagree holds an outlier, and a
    // sample whose points nearly coincide fixes no rotation; both are skipped without scoring.
    bool usable = true;
    for (int a = 0; a < 3 && usable; ++a) {
      const int i = s[a], j = s[(a + 1) % 3];
      const double ds = (src[i] - src[j]).norm(), dd = (dst[i] - dst[j]).norm();
      usable = std::abs(ds - dd) < 2.0 * t && ds > 2.0 * t;
    }
    if (!usable) continue;
    Eigen::Isometry3d T;
    if (!hornAlign({src[s[0]], src[s[1]], src[s[2]]}, {dst[s[0]], dst[s[1]], dst[s[2]]}, T)) continue;
    const double cost = msacScore(src, dst, T, t, &inliers);
    if (cost < best_cost) {
      best_cost = cost;
      best = T;
      best_inliers = int(inliers.size());
      // Adaptive stop (99.9 % confidence of one all-inlier sample given the inlier fraction so far).
      const double w = double(best_inliers) / n;
      const double p_good = w * w * w;
      if (p_good >= 1.0 - 1e-12)
        needed = it + 1;
      else if (p_good > 0.0)
        needed = std::min<long>(options.ransac_iterations, long(std::ceil(std::log(1e-3) / std::log1p(-p_good))));
    }
  }
  if (best_inliers < 3) {
    result.failure = "no consistent 3-point sample";
    return result;
  }
  // Refit on the inliers until the set is stable (a few rounds at most).
  Eigen::Isometry3d T = best;
  msacScore(src, dst, T, t, &inliers);
  for (int round = 0; round < 5; ++round) {
    std::vector<Eigen::Vector3d> a, b;
    for (int i : inliers) {
      a.push_back(src[i]);
      b.push_back(dst[i]);
    }
    Eigen::Isometry3d refit;
    if (!hornAlign(a, b, refit)) break;
    std::vector<int> next;
    msacScore(src, dst, refit, t, &next);
    if (next.size() < inliers.size()) break;  // the refit must not lose support
    T = refit;
    const bool same = next == inliers;
    inliers = std::move(next);
    if (same) break;
  }
  result.T_dst_src = T;
  result.inliers = inliers;
  result.inlier_ratio = double(inliers.size()) / n;
  double se = 0;
  for (int i : inliers) se += (T * src[i] - dst[i]).squaredNorm();
  result.rmse = inliers.empty() ? 0.0 : std::sqrt(se / inliers.size());
  result.valid = int(inliers.size()) >= options.min_inliers;
  if (!result.valid) result.failure = fmt::format("{} MSAC inliers, need {}", inliers.size(), options.min_inliers);
  return result;
}

FeatureRegistration registerFeatures(const FeatureFrame& current, const FeatureFrame& reference,
                                     const FeatureOptions& options) {
  FeatureRegistration out;
  const std::vector<FeatureMatch> matches = matchFeatures(current, reference, options);
  out.matches = int(matches.size());
  std::vector<Eigen::Vector3d> src, dst;
  for (const auto& m : matches) {
    src.push_back(current.points[m.current]);
    dst.push_back(reference.points[m.reference]);
  }
  const RansacResult r = ransacRigid(src, dst, options);
  out.inliers = int(r.inliers.size());
  out.inlier_ratio = r.inlier_ratio;
  out.rmse = r.rmse;
  out.valid = r.valid;
  out.T_ref_cur = r.T_dst_src;
  if (!r.valid)
    out.failure = fmt::format("features: {} (keypoints with depth {} / {}, matches {})", r.failure, current.size(),
                              reference.size(), matches.size());
  return out;
}

}  // namespace rgbdslam
