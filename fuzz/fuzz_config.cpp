// The run configuration (YAML over the defaults); whatever is accepted must validate and round-trip.
#include "fuzz_common.h"
#include "rgbdslam/pipeline/config.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  rgbdslam::fuzz::expectOnlyErrors([&] {
    rgbdslam::RunOptions o;
    rgbdslam::applyYamlConfig(text, "fuzz.yaml", o);
    rgbdslam::validate(o);
    rgbdslam::RunOptions back;
    rgbdslam::applyYamlConfig(rgbdslam::configToYaml(o), "printed", back);
    if (rgbdslam::configToJson(back) != rgbdslam::configToJson(o)) std::abort();
  });
  return 0;
}
