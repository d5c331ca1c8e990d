rgbdslam_add_test(test_odometry
  SOURCES test_preprocess.cpp test_projective_icp.cpp
  DEPS rgbdslam::odometry)
rgbdslam_add_test(test_tracker
  SOURCES test_tracker.cpp
  DEPS rgbdslam::odometry rgbdslam::synth rgbdslam::eval)
rgbdslam_add_test(test_grid
  SOURCES test_grid_features.cpp test_grid_odometry.cpp
  DEPS rgbdslam::odometry rgbdslam::synth rgbdslam::eval)
rgbdslam_add_test(test_features
  SOURCES test_features.cpp
  DEPS rgbdslam::odometry rgbdslam::synth)
rgbdslam_add_test(test_recovery
  SOURCES test_recovery.cpp
  DEPS rgbdslam::odometry rgbdslam::synth rgbdslam::eval)
rgbdslam_add_test(test_recovery_pipeline
  SOURCES test_recovery_pipeline.cpp
  DEPS rgbdslam::pipeline)
rgbdslam_add_test(test_motion_mask
  SOURCES test_motion_mask.cpp
  DEPS rgbdslam::odometry rgbdslam::synth rgbdslam::eval)
rgbdslam_add_test(test_simd
  SOURCES test_simd.cpp gather_lanes_simd.cpp
  DEPS rgbdslam::odometry rgbdslam::synth hwy::hwy)
target_include_directories(test_simd PRIVATE ${PROJECT_SOURCE_DIR}/src)  # the plain-data kernel headers
# Every kernel test once more with each way of gathering forced (src/core/gather-inl.h: the default depends on the
# CPU's vendor, so each CI machine would otherwise test one of them only).
foreach(gathers instruction loads)
  add_test(NAME Simd.AllKernelsWithGathersBy_${gathers} COMMAND test_simd)
  set_tests_properties(Simd.AllKernelsWithGathersBy_${gathers} PROPERTIES ENVIRONMENT RGBDSLAM_GATHER=${gathers} TIMEOUT 600)
endforeach()
