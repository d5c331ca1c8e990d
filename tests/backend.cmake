rgbdslam_add_test(test_backend
  SOURCES test_bounded_queue.cpp test_pose_graph.cpp test_submap.cpp test_slam_backend.cpp test_tsdf_submap.cpp
  DEPS rgbdslam::backend rgbdslam::odometry rgbdslam::synth rgbdslam::eval)
rgbdslam_add_test(test_backend_real
  SOURCES test_backend_real.cpp
  DEPS rgbdslam::pipeline)
