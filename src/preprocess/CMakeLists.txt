rgbdslam_add_module(preprocess
  SOURCES frame_pyramid.cpp filters.cpp colour.cpp landmarks.cpp
  DEPS rgbdslam_core rgbdslam_io)
