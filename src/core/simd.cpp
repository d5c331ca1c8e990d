#include "rgbdslam/core/simd.h"

#include <hwy/highway.h>
#include <hwy/targets.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <mutex>

#include "rgbdslam/core/error.h"

namespace rgbdslam::simd {
namespace {

std::mutex& registryMutex() {
  static std::mutex m;
  return m;
}
std::map<std::string, TargetFn>& registry() {
  static std::map<std::string, TargetFn> r;
  return r;
}

/// Highway targets to switch off for a path (better ones than the path names).
std::int64_t disabledTargets(Path p) {
  constexpr std::int64_t avx512 = HWY_AVX3 | HWY_AVX3_DL;
  switch (p) {
    case Path::Auto:
    case Path::Avx512: return 0;
    case Path::Avx2: return avx512;
    case Path::Sse4: return avx512 | HWY_AVX2;
    case Path::Scalar: return avx512 | HWY_AVX2 | HWY_SSE4 | HWY_SSSE3;
  }
  return 0;
}

std::atomic<int> g_path{-1};  // -1: RGBDSLAM_SIMD not read yet
std::once_flag g_env_once;

void apply(Path p) {
  hwy::DisableTargets(disabledTargets(p));
  g_path.store(int(p));
}

void readEnvironment() {
  std::call_once(g_env_once, [] {
    if (g_path.load() >= 0) return;  // setPath() came first
    const char* env = std::getenv("RGBDSLAM_SIMD");
    apply(env && *env ? parsePath(env) : Path::Auto);
  });
}

bool initialGatherLoads() {
  const char* env = std::getenv("RGBDSLAM_GATHER");
  const std::string v = env ? env : "";
  if (v == "instruction") return false;
  if (v == "loads") return true;
  if (!v.empty() && v != "auto")
    std::fprintf(stderr, "RGBDSLAM_GATHER: unknown value '%s' (known: auto, instruction, loads); using auto\n", env);
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
  return __builtin_cpu_is("amd");
#else
  return false;  // the loads exist on the x86 targets only
#endif
}

}  // namespace

namespace detail {
bool gather_loads = initialGatherLoads();
}

Gathers gathers() { return detail::gather_loads ? Gathers::Loads : Gathers::Instruction; }
void setGathers(Gathers g) { detail::gather_loads = g == Gathers::Loads; }

Path parsePath(const std::string& name) {
  for (Path p : {Path::Auto, Path::Scalar, Path::Sse4, Path::Avx2, Path::Avx512})
    if (name == pathName(p)) return p;
  fail("RGBDSLAM_SIMD: unknown value '{}' (known: auto, scalar, sse4, avx2, avx512)", name);
}

const char* pathName(Path p) {
  switch (p) {
    case Path::Auto: return "auto";
    case Path::Scalar: return "scalar";
    case Path::Sse4: return "sse4";
    case Path::Avx2: return "avx2";
    case Path::Avx512: return "avx512";
  }
  return "auto";
}

Path path() {
  readEnvironment();
  return Path(g_path.load());
}

bool scalar() { return path() == Path::Scalar; }

void setPath(Path p) {
  readEnvironment();
  apply(p);
}

KernelRegistration::KernelRegistration(const char* name, TargetFn target) {
  std::lock_guard lock(registryMutex());
  registry()[name] = target;
}

std::string cpuModel() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) != 0) continue;
    const auto colon = line.find(':');
    if (colon == std::string::npos) break;
    std::string model = line.substr(colon + 1);
    model.erase(0, model.find_first_not_of(" \t"));
    return model;
  }
  return "unknown";
}

nlohmann::json simdReport() {
  readEnvironment();
  nlohmann::json cpu = nlohmann::json::array();
  // What the CPU supports among the targets the kernels are compiled for, regardless of RGBDSLAM_SIMD (the
  // mask is restored below).
  hwy::DisableTargets(0);
  for (std::int64_t t = hwy::SupportedTargets() & HWY_TARGETS; t != 0; t &= t - 1)
    cpu.push_back(hwy::TargetName(t & -t));
  apply(path());
  nlohmann::json kernels = nlohmann::json::object();
  {
    std::lock_guard lock(registryMutex());
    for (const auto& [name, target] : registry()) kernels[name] = target();
  }
  return {{"cpu_model", cpuModel()},
          {"requested", pathName(path())},
          {"cpu_targets", cpu},
          {"gathers", gathers() == Gathers::Loads ? "loads" : "instruction"},
          {"kernels", kernels}};
}

}  // namespace rgbdslam::simd
