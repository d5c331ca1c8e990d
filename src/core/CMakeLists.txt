rgbdslam_add_module(core
  SOURCES se3.cpp camera.cpp simd.cpp
  DEPS Eigen3::Eigen TBB::tbb fmt::fmt spdlog::spdlog Threads::Threads hwy::hwy nlohmann_json::nlohmann_json)
