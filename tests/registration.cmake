rgbdslam_add_test(test_registration
  SOURCES test_registration.cpp
  DEPS rgbdslam::registration rgbdslam::io)
