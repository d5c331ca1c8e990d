rgbdslam_add_module(odometry
  SOURCES motion_model.cpp projective_icp.cpp frame_to_frame_icp.cpp frame_to_frame_registration.cpp
          tracker_factory.cpp depth_contours.cpp distance_map.cpp hypothesis_grid.cpp grid_tracker.cpp
          features.cpp feature_tracker.cpp kalman_motion.cpp tracking_health.cpp recovery.cpp frame_to_model.cpp
          grid_simd.cpp icp_simd.cpp contours_simd.cpp
          motion_mask.cpp masking_tracker.cpp
  DEPS rgbdslam_mapping rgbdslam_registration rgbdslam_preprocess rgbdslam_io
       opencv_core opencv_imgproc opencv_features2d opencv_objdetect)
target_link_libraries(rgbdslam_odometry PRIVATE hwy::hwy)
# Highway kernels include themselves by a path below src/ (HWY_TARGET_INCLUDE).
target_include_directories(rgbdslam_odometry PRIVATE ${PROJECT_SOURCE_DIR}/src)
# No FMA contraction: the table and distance-map kernels stay bit-identical to their scalar twins (the
# likelihood kernel asks for its FMAs explicitly).
set_source_files_properties(grid_simd.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
# The contours' Sobel step: vector and scalar bodies (contour_kernels.h) bit-identical.
set_source_files_properties(contours_simd.cpp depth_contours.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
