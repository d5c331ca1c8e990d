#pragma once
// Portable SIMD with run-time dispatch (Google Highway, libhwy-dev): every vector kernel is compiled once per
// x86 target (SSSE3, SSE4, AVX2, AVX-512) from one source and the best one the CPU runs is picked at the first
// call. Each kernel keeps a plain scalar reference (tested against the vector paths).
//
// RGBDSLAM_SIMD=auto|scalar|sse4|avx2|avx512 forces a path for the whole process (read once, at the first
// kernel call or simdReport()): `scalar` runs the scalar references, the others cap Highway's target (a CPU
// without the asked-for set gets the best it has, and simdReport() says what ran). Anything else is an error.
#include <nlohmann/json.hpp>
#include <string>

namespace rgbdslam::simd {

enum class Path { Auto, Scalar, Sse4, Avx2, Avx512 };

/// The path in force (RGBDSLAM_SIMD on first use, or the last setPath()).
Path path();
/// True when the scalar references must run (RGBDSLAM_SIMD=scalar or setPath(Path::Scalar)).
bool scalar();
/// Force a path in this process (tests and benchmarks compare paths this way); the next dispatch obeys it.
void setPath(Path p);
/// "auto", "scalar", "sse4", "avx2", "avx512"; parsePath fails (rgbdslam::Error) on anything else.
const char* pathName(Path p);
Path parsePath(const std::string& name);

/// How the vector kernels gather (src/core/gather-inl.h): by the gather instruction, or by scalar loads inserted
/// into the vector (AVX2 and AVX-512 targets). Loads are the default on AMD CPUs, whose gather instructions are
/// slower than that (Zen 4: 0.56 against 0.43 ns per element for 8 lanes, 0.53 against 0.41 for 16; docs/mapping.md,
/// Thirteenth round), the instruction elsewhere (Intel's gathers are about as fast as the loads or faster).
/// RGBDSLAM_GATHER=auto|instruction|loads forces one (read once, at static initialisation). Both give the same
/// values, so the same results bit for bit.
enum class Gathers { Instruction, Loads };
Gathers gathers();
void setGathers(Gathers g);  ///< tests and benchmarks compare both this way
namespace detail {
extern bool gather_loads;  ///< read by the kernels' gathers (gathers() == Gathers::Loads)
}

/// A kernel's name and a function that returns the instruction set its dispatcher picks now ("AVX2",
/// "AVX3" = AVX-512, "SSE4", "EMU128" = Highway's portable fallback; "scalar" when the scalar reference runs).
/// Kernels register themselves from their translation units (a static KernelRegistration).
using TargetFn = std::string (*)();
struct KernelRegistration {
  KernelRegistration(const char* name, TargetFn target);
};

/// {"cpu_model", "requested" (RGBDSLAM_SIMD or "auto"), "cpu_targets" (what the CPU supports, best first),
///  "gathers": "instruction" | "loads", "kernels": {name: instruction set}} for run.json. cpu_targets: the
///  compiled targets the CPU runs, best first.
nlohmann::json simdReport();

/// The CPU model line of /proc/cpuinfo ("unknown" when it cannot be read).
std::string cpuModel();

}  // namespace rgbdslam::simd
