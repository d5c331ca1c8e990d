find_package(GTest REQUIRED)
include(GoogleTest)

# Tests find real data in ../shared/data relative to the source tree (GTEST_SKIP when absent).
set(RGBDSLAM_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "Real RGB-D sequences for tests")

# rgbdslam_add_test(NAME SOURCES ... DEPS ...)
function(rgbdslam_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    RGBDSLAM_DATA_DIR="${RGBDSLAM_DATA_DIR}"
    RGBDSLAM_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  rgbdslam_set_warnings(${name})
  if(RGBDSLAM_TSAN)
    # Listed when ctest runs (with the tsan preset's TSAN_OPTIONS and suppressions), not at build time: the
    # uninstrumented system libraries report at load time (libOpenNI2's static initialisers).
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 DISCOVERY_MODE PRE_TEST PROPERTIES TIMEOUT 600)
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
  endif()
endfunction()

rgbdslam_add_test(test_core SOURCES test_se3.cpp test_camera.cpp DEPS rgbdslam::core)
foreach(area io eval synth preprocess search registration mapping odometry backend pipeline report python ros)
  include(${CMAKE_CURRENT_SOURCE_DIR}/${area}.cmake)
endforeach()
