rgbdslam_add_module(odometry
  SOURCES motion_model.cpp projective_icp.cpp frame_to_frame_icp.cpp frame_to_frame_registration.cpp
          tracker_factory.cpp frame_to_model.cpp
  DEPS rgbdslam_mapping rgbdslam_registration rgbdslam_preprocess rgbdslam_io)
