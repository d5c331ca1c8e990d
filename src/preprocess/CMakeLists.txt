rgbdslam_add_module(preprocess
  SOURCES frame_pyramid.cpp
  DEPS rgbdslam_core)
