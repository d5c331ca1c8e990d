rgbdslam_add_test(test_odometry
  SOURCES test_preprocess.cpp test_projective_icp.cpp
  DEPS rgbdslam::odometry)
rgbdslam_add_test(test_tracker
  SOURCES test_tracker.cpp
  DEPS rgbdslam::odometry rgbdslam::synth rgbdslam::eval)
rgbdslam_add_test(test_motion_mask
  SOURCES test_motion_mask.cpp
  DEPS rgbdslam::odometry rgbdslam::synth rgbdslam::eval)
