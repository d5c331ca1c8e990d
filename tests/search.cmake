rgbdslam_add_test(test_search
  SOURCES test_search.cpp
  DEPS rgbdslam::search rgbdslam::io)
