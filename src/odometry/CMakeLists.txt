rgbdslam_add_module(odometry
  SOURCES motion_model.cpp projective_icp.cpp frame_to_frame_icp.cpp frame_to_frame_registration.cpp
          tracker_factory.cpp depth_contours.cpp distance_map.cpp hypothesis_grid.cpp grid_tracker.cpp
  DEPS rgbdslam_registration rgbdslam_preprocess rgbdslam_io)
