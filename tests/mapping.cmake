rgbdslam_add_test(test_mapping
  SOURCES test_block_hash.cpp test_tsdf_volume.cpp test_marching_cubes.cpp test_frame_to_model.cpp
  DEPS rgbdslam::mapping rgbdslam::odometry rgbdslam::synth rgbdslam::eval)
