rgbdslam_add_module(odometry
  SOURCES motion_model.cpp projective_icp.cpp frame_to_frame_icp.cpp frame_to_frame_registration.cpp
          tracker_factory.cpp motion_mask.cpp masking_tracker.cpp
  DEPS rgbdslam_registration rgbdslam_preprocess rgbdslam_io opencv_core opencv_imgproc opencv_objdetect)
