rgbdslam_add_test(test_pipeline
  SOURCES test_pipeline.cpp
  DEPS rgbdslam::pipeline)
