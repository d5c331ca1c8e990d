#pragma once
// Whole-file reads with bounds and truthful messages, and atomic writes, shared by every reader and writer so
// that no input can exhaust memory and no output is ever left half-written under its final name.
#include <cstdint>
#include <string>
#include <string_view>

namespace rgbdslam {

/// Default bound of readFileBytes (1 GiB) and of readTextFile (256 MiB).
inline constexpr std::uint64_t kMaxFileBytes = std::uint64_t(1) << 30;
inline constexpr std::uint64_t kMaxTextFileBytes = std::uint64_t(256) << 20;

/// Why `path` cannot be read as a regular file ("is missing", "is a symlink loop", "is a folder, not a file",
/// "is a device, FIFO or socket, not a regular file", "cannot be read: Permission denied"), or "" when it can.
std::string pathProblem(const std::string& path);

/// Whole file as bytes. Error naming the file: missing, symlink loop, a folder, not a regular file (a device
/// such as /dev/zero, a FIFO), unreadable, or larger than max_bytes.
std::string readFileBytes(const std::string& path, std::uint64_t max_bytes = kMaxFileBytes);

/// A text file (`what` names it in messages, e.g. "list file"): readFileBytes, then a leading UTF-8 byte-order
/// mark is dropped, and NUL bytes (binary content) are an Error.
std::string readTextFile(const std::string& path, const std::string& what,
                         std::uint64_t max_bytes = kMaxTextFileBytes);

/// `text` with every byte outside printable ASCII shown as \xNN, cut to max_chars (for quoting file content
/// and user input in messages: a BOM or binary garbage must be visible, never sent raw to the terminal).
std::string printable(std::string_view text, std::size_t max_chars = 80);

/// Why a file cannot be written at `path` ("is a folder, not a file", "cannot be written: its folder 'x' does
/// not exist", "... is not writable"), or "" when it can be tried.
std::string writeProblem(const std::string& path);

/// Writes "<path>.tmp" and renames it over path, so readers (and a run killed at any
/// moment) never see a half-written file under the final name. Error naming the file when it cannot be
/// written (disk full: the temporary file is removed, an earlier file at `path` is left as it was).
void writeFileAtomic(const std::string& path, std::string_view bytes);

}  // namespace rgbdslam
