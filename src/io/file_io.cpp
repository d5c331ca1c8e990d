#include "rgbdslam/io/file_io.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>

#include "rgbdslam/core/error.h"

namespace rgbdslam {

namespace fs = std::filesystem;

std::string pathProblem(const std::string& path) {
  if (path.empty()) return "is an empty path";
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    const int err = errno;
    if (err == ELOOP) return "is a symlink loop";
    if (err == ENOENT) {
      struct stat lst {};
      if (::lstat(path.c_str(), &lst) == 0 && S_ISLNK(lst.st_mode)) return "is a broken symlink (its target is missing)";
      return "is missing";
    }
    if (err == ENOTDIR) return "is missing (a component of the path is not a folder)";
    if (err == ENAMETOOLONG) return "is too long a path";
    return fmt::format("cannot be read: {}", std::strerror(err));
  }
  if (S_ISDIR(st.st_mode)) return "is a folder, not a file";
  if (!S_ISREG(st.st_mode)) return "is a device, FIFO or socket, not a regular file";
  if (::access(path.c_str(), R_OK) != 0) return fmt::format("cannot be read: {}", std::strerror(errno));
  return "";
}

std::string readFileBytes(const std::string& path, std::uint64_t max_bytes) {
  if (const std::string problem = pathProblem(path); !problem.empty()) fail("'{}' {}", path, problem);
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail("cannot open '{}' for reading: {}", path, std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    fail("'{}' is not a regular file", path);
  }
  if (std::uint64_t(st.st_size) > max_bytes) {
    ::close(fd);
    fail("'{}' is {} MiB; at most {} MiB are read", path, std::uint64_t(st.st_size) >> 20, max_bytes >> 20);
  }
  std::string bytes;
  bytes.reserve(std::size_t(st.st_size));
  char buffer[1 << 16];
  for (;;) {  // also bounded while reading: a file may grow (or a /proc file report size 0)
    const ssize_t n = ::read(fd, buffer, sizeof buffer);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      fail("error while reading '{}': {}", path, std::strerror(err));
    }
    if (n == 0) break;
    if (bytes.size() + std::size_t(n) > max_bytes) {
      ::close(fd);
      fail("'{}' is larger than {} MiB, the most that is read", path, max_bytes >> 20);
    }
    bytes.append(buffer, std::size_t(n));
  }
  ::close(fd);
  return bytes;
}

std::string readTextFile(const std::string& path, const std::string& what, std::uint64_t max_bytes) {
  std::string text;
  try {
    text = readFileBytes(path, max_bytes);
  } catch (const Error& e) {
    fail("{} {}", what, e.what());
  }
  if (text.size() >= 3 && text.compare(0, 3, "\xef\xbb\xbf") == 0) text.erase(0, 3);  // UTF-8 byte-order mark
  if (const auto nul = text.find('\0'); nul != std::string::npos) {
    const std::size_t line = 1 + std::size_t(std::count(text.begin(), text.begin() + std::ptrdiff_t(nul), '\n'));
    fail("{} '{}' is binary, not text (a NUL byte on line {})", what, path, line);
  }
  return text;
}

std::string printable(std::string_view text, std::size_t max_chars) {
  std::string out;
  for (unsigned char ch : text) {
    if (out.size() >= max_chars) {
      out += "...";
      break;
    }
    if (ch >= 0x20 && ch < 0x7f) out += char(ch);
    else if (ch == '\t') out += "\\t";
    else out += fmt::format("\\x{:02x}", ch);
  }
  return out;
}

std::string writeProblem(const std::string& path) {
  if (path.empty()) return "is an empty path";
  std::error_code ec;
  const fs::path p(path);
  if (fs::is_directory(p, ec)) return "is a folder, not a file";
  const fs::path parent = p.parent_path().empty() ? fs::path(".") : p.parent_path();
  if (!fs::is_directory(parent, ec)) return fmt::format("cannot be written: its folder '{}' does not exist", parent.string());
  if (::access(parent.c_str(), W_OK) != 0)
    return fmt::format("cannot be written: its folder '{}' is not writable ({})", parent.string(), std::strerror(errno));
  return "";
}

void writeFileAtomic(const std::string& path, std::string_view bytes) {
  if (const std::string problem = writeProblem(path); !problem.empty()) fail("'{}' {}", path, problem);
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail("cannot open '{}' for writing: {}", tmp, std::strerror(errno));
  auto abandon = [&](const char* doing) {
    const int err = errno;
    ::close(fd);
    ::unlink(tmp.c_str());
    fail("error while {} '{}': {}{}", doing, tmp, std::strerror(err), err == ENOSPC ? " (disk full)" : "");
  };
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      abandon("writing");
    }
    done += std::size_t(n);
  }
  // No fsync: the rename alone guarantees that a killed process leaves the old file or the whole new one
  // (only a power cut could lose the page cache; fsync per image made `synth` several times slower).
  if (::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    fail("error while closing '{}': {}", tmp, std::strerror(err));
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    fail("cannot rename '{}' to '{}': {}", tmp, path, std::strerror(err));
  }
}

}  // namespace rgbdslam
