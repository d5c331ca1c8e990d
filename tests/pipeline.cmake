rgbdslam_add_test(test_pipeline
  SOURCES test_pipeline.cpp test_pipeline_backend.cpp
  DEPS rgbdslam::pipeline)
rgbdslam_add_test(test_pipeline_moving
  SOURCES test_pipeline_moving.cpp
  DEPS rgbdslam::pipeline)
rgbdslam_add_test(test_pipeline_synthetic
  SOURCES test_pipeline_synthetic.cpp
  DEPS rgbdslam::pipeline)
rgbdslam_add_test(test_config
  SOURCES test_config.cpp test_cli_hardening.cpp
  DEPS rgbdslam::pipeline yaml-cpp)
target_compile_definitions(test_config PRIVATE RGBDSLAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
rgbdslam_add_test(test_slam_facade
  SOURCES test_slam_facade.cpp
  DEPS rgbdslam::pipeline)
