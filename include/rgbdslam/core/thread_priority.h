#pragma once

#if defined(__linux__) && defined(__GLIBC__)
#include <sys/resource.h>
#include <unistd.h>
#endif

namespace rgbdslam {

/// Lowers the calling thread's priority to `nice` (Linux: per thread, and lowering needs no privilege), so that it
/// takes the cores the frame loop leaves. False where it could not (elsewhere: a no-op, true); a failure only costs
/// speed.
inline bool niceThisThread(int nice) {
#if defined(__linux__) && defined(__GLIBC__)
  return setpriority(PRIO_PROCESS, static_cast<id_t>(gettid()), nice) == 0;
#else
  (void)nice;
  return true;
#endif
}

}  // namespace rgbdslam
