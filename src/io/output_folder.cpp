#include "rgbdslam/io/output_folder.h"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "rgbdslam/core/error.h"
#include "rgbdslam/io/file_io.h"

namespace rgbdslam {
namespace {

namespace fs = std::filesystem;

void collectPaths(const nlohmann::json& j, std::vector<std::string>& out) {
  if (j.is_string()) out.push_back(j.get<std::string>());
  else if (j.is_array() || j.is_object())
    for (const auto& v : j) collectPaths(v, out);
}

/// Whether `p` names something inside `folder` (both made absolute and normal; no "..").
bool inside(const fs::path& folder, const fs::path& p) {
  std::error_code ec;
  const fs::path f = fs::weakly_canonical(folder, ec);
  const fs::path q = fs::weakly_canonical(p, ec);
  auto fi = f.begin(), qi = q.begin();
  for (; fi != f.end(); ++fi, ++qi)
    if (qi == q.end() || *fi != *qi) return false;
  return qi != q.end();
}

}  // namespace

OutputFolder::OutputFolder(std::string path) : path_(std::move(path)) {
  if (path_.empty()) fail("the output folder is an empty path");
  std::error_code ec;
  if (fs::exists(path_, ec) && !fs::is_directory(path_, ec)) fail("output folder '{}' is a file, not a folder", path_);
  fs::create_directories(path_, ec);
  if (ec) fail("cannot create output folder '{}': {}", path_, ec.message());
  // A probe file proves more than access(W_OK): a read-only mount, a full disk and ACLs all show here.
  const std::string probe = file(fmt::format(".rgbdslam-write-test-{}", ::getpid()));
  try {
    writeFileAtomic(probe, "probe\n");
  } catch (const Error& e) {
    fail("output folder '{}' is not writable: {}", path_, e.what());
  }
  fs::remove(probe, ec);
}

std::string OutputFolder::file(const std::string& name) const { return (fs::path(path_) / name).string(); }

std::vector<std::string> OutputFolder::removePreviousRun(const std::vector<std::string>& known) {
  std::vector<std::string> candidates;
  const fs::path folder(path_);
  const std::string run_json = file("run.json");
  std::error_code ec;
  if (fs::is_regular_file(run_json, ec)) {
    try {
      const auto report = nlohmann::json::parse(readFileBytes(run_json, std::uint64_t(64) << 20));
      if (report.is_object() && report.contains("outputs")) collectPaths(report.at("outputs"), candidates);
    } catch (const std::exception&) {
      // A damaged run.json lists nothing; the known names below still go.
    }
  }
  for (auto& c : candidates)
    if (fs::path(c).is_relative() && !inside(folder, c)) c = (folder / c).string();  // written relative to the folder
  for (const auto& entry : fs::directory_iterator(folder, ec)) {
    const std::string name = entry.path().filename().string();
    bool match = name == "run.json" || (name.size() > 4 && name.compare(name.size() - 4, 4, ".tmp") == 0);
    for (const auto& k : known) {
      if (!k.empty() && k.back() == '*') match = match || name.rfind(k.substr(0, k.size() - 1), 0) == 0;
      else match = match || name == k;
    }
    if (match) candidates.push_back(entry.path().string());
  }
  std::vector<std::string> removed;
  for (const auto& c : candidates) {
    const fs::path p(c);
    if (!inside(folder, p)) continue;  // never outside the output folder, whatever run.json says
    if (!fs::is_regular_file(fs::symlink_status(p, ec)) && !fs::is_symlink(fs::symlink_status(p, ec))) continue;
    if (std::find(removed.begin(), removed.end(), p.string()) != removed.end()) continue;
    if (fs::remove(p, ec)) removed.push_back(p.string());
    else if (ec) fail("output folder '{}': cannot remove the previous run's '{}': {}", path_, c, ec.message());
  }
  return removed;
}

void OutputFolder::write(const std::string& name, std::string_view bytes) {
  const std::string p = file(name);
  writeFileAtomic(p, bytes);
  record(p);
}

void OutputFolder::record(const std::string& p) {
  if (std::find(written_.begin(), written_.end(), p) == written_.end()) written_.push_back(p);
}

}  // namespace rgbdslam
