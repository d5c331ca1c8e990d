rgbdslam_add_test(test_odometry
  SOURCES test_preprocess.cpp test_projective_icp.cpp
  DEPS rgbdslam::odometry)
