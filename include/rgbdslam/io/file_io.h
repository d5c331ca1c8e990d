#pragma once
// Whole-file reads and atomic writes, shared by every writer so no output is ever left half-written.
#include <string>
#include <string_view>

namespace rgbdslam {

/// Whole file as bytes. Error "missing" / "cannot read" naming the file.
std::string readFileBytes(const std::string& path);
/// Writes "<path>.tmp" and renames it over path, so readers never see a half-written file.
/// Error naming the file when it cannot be written.
void writeFileAtomic(const std::string& path, std::string_view bytes);

}  // namespace rgbdslam
