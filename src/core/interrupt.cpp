#include "rgbdslam/core/interrupt.h"

#include <atomic>

#include "rgbdslam/core/error.h"

namespace rgbdslam {
namespace {

std::atomic<int> g_signal{0};
std::atomic<bool> g_installed{false};
static_assert(std::atomic<int>::is_always_lock_free, "the signal handler needs a lock-free flag");

extern "C" void onSignal(int sig) {
  int expected = 0;
  if (!g_signal.compare_exchange_strong(expected, sig)) {
    // A second signal: the user insists. Default action now (async-signal-safe calls only).
    std::signal(sig, SIG_DFL);
    std::raise(sig);
  }
}

}  // namespace

InterruptGuard::InterruptGuard() {
  if (g_installed.exchange(true)) fail("InterruptGuard: only one may be installed at a time");
  struct sigaction action {};
  action.sa_handler = onSignal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;  // reads and writes in flight continue; the loop polls the flag
  sigaction(SIGINT, &action, &previous_int_);
  sigaction(SIGTERM, &action, &previous_term_);
}

InterruptGuard::~InterruptGuard() {
  sigaction(SIGINT, &previous_int_, nullptr);
  sigaction(SIGTERM, &previous_term_, nullptr);
  g_installed = false;
}

bool interruptRequested() { return g_signal.load(std::memory_order_relaxed) != 0; }
int interruptSignal() { return g_signal.load(std::memory_order_relaxed); }
const char* interruptSignalName() {
  switch (interruptSignal()) {
    case SIGINT: return "SIGINT";
    case SIGTERM: return "SIGTERM";
    default: return "";
  }
}
void clearInterrupt() { g_signal = 0; }

}  // namespace rgbdslam
