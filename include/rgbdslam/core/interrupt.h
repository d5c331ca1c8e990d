#pragma once
// Graceful interruption: SIGINT / SIGTERM set a flag that a frame loop polls between frames, so that a run
// finishes the frame in hand, writes what it has (the trajectory so far, run.json with status "interrupted")
// and exits, instead of dying with nothing written. A second signal while the first is pending ends the
// process at once (the default action), so a stuck run can still be stopped.
#include <csignal>

namespace rgbdslam {

/// Installs the handlers for its lifetime and restores the previous ones on destruction. One at a time.
class InterruptGuard {
 public:
  InterruptGuard();
  ~InterruptGuard();
  InterruptGuard(const InterruptGuard&) = delete;
  InterruptGuard& operator=(const InterruptGuard&) = delete;

 private:
  struct sigaction previous_int_ {}, previous_term_ {};
};

/// True once SIGINT or SIGTERM arrived while an InterruptGuard was installed (async-signal-safe flag).
bool interruptRequested();
/// The signal that arrived (SIGINT / SIGTERM), 0 when none.
int interruptSignal();
/// "SIGINT", "SIGTERM" or "" (for run.json and messages).
const char* interruptSignalName();
/// Forgets a received signal (a new run in the same process; tests).
void clearInterrupt();

}  // namespace rgbdslam
