#pragma once
// A run's output folder, so that what it holds after the run is true: checked writable before any work
// starts, cleared of the previous run's files before this run writes, every file written atomically
// (write-then-rename), and a record of what this run wrote (run.json "outputs").
#include <string>
#include <string_view>
#include <vector>

namespace rgbdslam {

class OutputFolder {
 public:
  /// Creates `path` (and parents) when missing and proves it writable by creating and removing a probe file.
  /// Error naming the folder and the reason (a file in the way, read-only, permission, disk full) -- before
  /// tracking starts, not after it.
  explicit OutputFolder(std::string path);

  const std::string& path() const { return path_; }
  /// path / name.
  std::string file(const std::string& name) const;

  /// Removes what a previous run left here, so that a failed or interrupted run cannot pass the earlier run's
  /// mesh, views or trajectory off as its own: every path listed under "outputs" in the folder's run.json (any
  /// depth; strings or lists of strings; only paths inside this folder), the names in `known` (files the
  /// programme writes, relative to the folder; a trailing '*' matches a prefix, e.g. "view_*"), run.json itself,
  /// and leftover "*.tmp" files of a killed run. Folders are never removed. Returns the removed paths.
  std::vector<std::string> removePreviousRun(const std::vector<std::string>& known);

  /// Writes `name` atomically (writeFileAtomic) and records it.
  void write(const std::string& name, std::string_view bytes);
  /// Records a file written by another writer (writePly, writeTumTrajectory, ...) as this run's output.
  void record(const std::string& path);
  /// This run's files, in the order written (full paths).
  const std::vector<std::string>& written() const { return written_; }

 private:
  std::string path_;
  std::vector<std::string> written_;
};

}  // namespace rgbdslam
