rgbdslam_add_module(core
  SOURCES se3.cpp camera.cpp simd.cpp interrupt.cpp undistort_simd.cpp
  DEPS Eigen3::Eigen TBB::tbb fmt::fmt spdlog::spdlog Threads::Threads)
# Private: Highway's compile definitions must not reach every dependent (simd.h itself needs only nlohmann/json).
target_link_libraries(rgbdslam_core PRIVATE hwy::hwy nlohmann_json::nlohmann_json)
# Highway kernels include themselves by a path below src/ (HWY_TARGET_INCLUDE); no FMA contraction, so the
# vector kernels stay bit-identical to the scalar ones.
target_include_directories(rgbdslam_core PRIVATE ${PROJECT_SOURCE_DIR}/src)
set_source_files_properties(undistort_simd.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
