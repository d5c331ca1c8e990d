rgbdslam_add_module(pipeline
  SOURCES odometry_pipeline.cpp config.cpp slam_backend_runner.cpp map_outputs.cpp source_factory.cpp slam.cpp run_reporter.cpp
  DEPS rgbdslam_odometry rgbdslam_backend rgbdslam_eval rgbdslam_synth rgbdslam_io_sources rgbdslam_io yaml-cpp nlohmann_json::nlohmann_json opencv_core)
target_compile_definitions(rgbdslam_pipeline PRIVATE RGBDSLAM_VERSION_STRING="${PROJECT_VERSION}")
