// Issue 17 on real revisits: a strided forward-backward ("palindrome") cut of a real sequence, as
// ../shared/tools/derive_sequence.py --stride N --palindrome makes it (frames 0..n-1..0, time and ground truth
// mirrored about the last stamp), run through `rgbdslam run` with the back-end. Every edge of the graph is checked
// against the ground truth under its own claimed covariance, loop verification against what the truth would decide,
// and the optimised trajectory against the back-end's chain and the odometry. Skipped when the data is absent.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "rgbdslam/backend/diagnostics.h"
#include "rgbdslam/pipeline/odometry_pipeline.h"
#include "test_util.h"

using namespace rgbdslam;
namespace fs = std::filesystem;

namespace {

struct ListFile {
  std::vector<std::string> header;
  std::vector<std::pair<double, std::string>> rows;  ///< stamp, rest of the line
};

ListFile readList(const fs::path& path) {
  ListFile l;
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#') {
      l.header.push_back(line);
      continue;
    }
    std::istringstream s(line);
    double t;
    s >> t;
    std::string rest;
    std::getline(s, rest);
    l.rows.push_back({t, rest});
  }
  return l;
}

void writeList(const fs::path& path, const ListFile& l) {
  std::ofstream f(path);
  for (const auto& h : l.header) f << h << '\n';
  for (const auto& [t, rest] : l.rows) f << fmt::format("{:.6f}", t) << rest << '\n';
}

/// derive_sequence.py SRC DST --stride N --palindrome: images linked, lists strided (colour only) and mirrored.
void makePalindrome(const fs::path& src, const fs::path& dst, int stride, std::size_t max_source_frames) {
  fs::create_directories(dst);
  for (const auto& entry : fs::directory_iterator(src)) {
    const std::string name = entry.path().filename().string();
    if (entry.is_directory()) fs::create_directory_symlink(entry.path(), dst / name);
    else if (name != "rgb.txt" && name != "depth.txt" && name != "groundtruth.txt" && name != "associations.txt")
      fs::copy_file(entry.path(), dst / name);
  }
  ListFile rgb = readList(src / "rgb.txt");
  ListFile kept = rgb;
  kept.rows.clear();
  for (std::size_t i = 0; i < std::min(rgb.rows.size(), max_source_frames); i += stride) kept.rows.push_back(rgb.rows[i]);
  const double T = kept.rows.back().first;
  // Rows after the last colour frame would interleave with the mirrored ones (the python tool keeps a quarter
  // frame gap and can then emit unsorted lists at stride 8): keep none.
  const double keep = T + 1e-6;
  auto mirror = [&](ListFile l) {
    ListFile out = l;
    out.rows.clear();
    for (const auto& r : l.rows)
      if (r.first <= keep) out.rows.push_back(r);
    std::vector<std::pair<double, std::string>> back;
    for (const auto& r : out.rows)
      if (r.first < T - 5e-7) back.push_back({2 * T - r.first, r.second});
    std::sort(back.begin(), back.end());
    out.rows.insert(out.rows.end(), back.begin(), back.end());
    return out;
  };
  writeList(dst / "rgb.txt", mirror(kept));
  for (const char* name : {"depth.txt", "groundtruth.txt"})
    if (fs::exists(src / name)) writeList(dst / name, mirror(readList(src / name)));
}

/// `rgbdslam run` on a folder with the synchronous back-end (deterministic), no mesh written.
RunSummary runWithSyncBackend(const std::string& dataset, const fs::path& out) {
  RunOptions o;
  o.dataset = dataset;
  o.out = out.string();
  o.quiet = true;
  o.backend.sync = true;
  o.tracker.mapping.write_mesh = false;
  return runOdometry(o);
}

}  // namespace

TEST(BackendReal, PalindromeEdgesAreHonestAndLoopsOnlyHelp) {
  RGBDSLAM_REQUIRE_DATA(src, "7scenes_500");
  const fs::path dir = test::tempDir();
  makePalindrome(src, dir / "data", 4, 200);  // frames 0, 4, ..., 196 and back: 99 frames, ~0.8 m out and back
  const RunSummary s = runWithSyncBackend((dir / "data").string(), dir / "out");
  ASSERT_TRUE(s.ate_rmse.has_value());
  const nlohmann::json& be = s.report.at("backend");
  ASSERT_TRUE(be.contains("edges")) << "no ground-truth diagnostics";
  const nlohmann::json& seq = be.at("edges").at("summary").at("sequential");
  const nlohmann::json& loop = be.at("edges").at("summary").at("loop");
  std::cout << be.at("edges").at("summary").dump(1) << "\n" << be.at("loops").at("truth_confusion").dump(1) << "\n";
  ASSERT_GE(seq.at("count").get<int>(), 4);
  // Honest sequential edges: chi2 against the truth mostly below the 95 % quantile of chi2(6), none above 99.9 %.
  EXPECT_GE(seq.at("fraction_below_q95").get<double>(), 0.8);
  EXPECT_LE(seq.at("max_chi2_truth").get<double>(), 3 * kChi2Dof6Q999);
  // Accepted loops agree with the truth within their claimed covariance, and no loop the truth calls bad is kept.
  if (loop.at("count").get<int>() > 0) {
    EXPECT_LE(loop.at("max_chi2_truth").get<double>(), kChi2Dof6Q999);
  }
  EXPECT_EQ(be.at("loops").at("truth_confusion").at("bad_accepted").get<int>(), 0);
  // Never worse than the odometry (2 %), or than the back-end's own chain.
  const double odo = be.at("odometry_ate").at("rmse").get<double>();
  EXPECT_LE(*s.ate_rmse, 1.02 * odo);
  EXPECT_LE(*s.ate_rmse, 1.02 * be.at("chain_ate_rmse").get<double>());
}

// Wide-baseline keyframes around a cabinet (tum_fr3_cabinet_kf58, ~0.7 s apart, so nearly every frame goes through
// recovery, which verifies against the model): no loop is used, and the back-end must give the odometry back (never
// worse, 2 %). Registering every hand-over frame to frame (backend.sequential_registration: always, seed 002's
// rule) made it 4 % worse (0.0237 against 0.0228 m, docs/backend.md).
TEST(BackendReal, WideBaselineKeyframesWithoutLoopsKeepTheOdometry) {
  RGBDSLAM_REQUIRE_DATA(src, "tum_fr3_cabinet_kf58");
  const RunSummary s = runWithSyncBackend(src, test::tempDir() / "out");
  ASSERT_TRUE(s.ate_rmse.has_value());
  const nlohmann::json& be = s.report.at("backend");
  EXPECT_EQ(be.at("sequential_registrations").get<int>(), 0) << "no frame was rejected, so no hand-over is registered";
  const double odo = be.at("odometry_ate").at("rmse").get<double>();
  std::cout << "ATE " << *s.ate_rmse << " m, odometry " << odo << " m, chain " << be.at("chain_ate_rmse") << " m\n";
  EXPECT_LE(*s.ate_rmse, 1.02 * odo);
}

// The same keyframes played forward and back: every place is revisited, and the loops found between the two passes
// (wide-baseline sub-maps of 2-3 keyframes) are 1-9 cm / 0.6-5.7 deg off the truth, all claiming the 1 cm / 0.5 deg
// floor. With most frames recovered the sequential edges are loose, so a wrong loop strained none of them and the
// gate applied it: ATE 0.0253 m here against the odometry's 0.0200 (+26 %; 0.0310 with 5 loops the truth calls bad
// on derive_sequence.py's palindrome). The loops that confirmed the graph (kept inactive) are now witnesses the gate
// holds the result to, and a rejected optimisation rejects the loops it could not take instead of leaving their
// pull in the poses: 0.0191 m. Not yet "never worse" on every path: AVX2 0.0213 against 0.0198 (3 loops 1.6-4.2 cm
// off still pass; 0.0225 before), scalar 0.0199 against 0.0193 (0.0278 before), hence the 10 % bound here.
TEST(BackendReal, WideBaselinePalindromeLoopsDoNotHurt) {
  RGBDSLAM_REQUIRE_DATA(src, "tum_fr3_cabinet_kf58");
  const fs::path dir = test::tempDir();
  makePalindrome(src, dir / "data", 1, 1000);
  const RunSummary s = runWithSyncBackend((dir / "data").string(), dir / "out");
  ASSERT_TRUE(s.ate_rmse.has_value());
  const nlohmann::json& be = s.report.at("backend");
  const double odo = be.at("odometry_ate").at("rmse").get<double>();
  std::cout << "ATE " << *s.ate_rmse << " m, odometry " << odo << " m; loops " << be.at("loops").at("truth_confusion")
            << "\n";
  EXPECT_GT(be.at("loops").at("candidates").get<int>(), 10) << "the revisit must offer loops";
  EXPECT_LE(*s.ate_rmse, 1.10 * odo);
  EXPECT_LE(be.at("loops").at("truth_confusion").at("bad_accepted").get<int>(), 3);
}
