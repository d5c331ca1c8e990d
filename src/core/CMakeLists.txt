rgbdslam_add_module(core
  SOURCES se3.cpp camera.cpp simd.cpp interrupt.cpp
  DEPS Eigen3::Eigen TBB::tbb fmt::fmt spdlog::spdlog Threads::Threads)
# Private: Highway's compile definitions must not reach every dependent (simd.h itself needs only nlohmann/json).
target_link_libraries(rgbdslam_core PRIVATE hwy::hwy nlohmann_json::nlohmann_json)
