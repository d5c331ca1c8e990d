rgbdslam_add_module(preprocess
  SOURCES frame_pyramid.cpp filters.cpp colour.cpp landmarks.cpp preprocess_simd.cpp
  DEPS rgbdslam_core rgbdslam_io)
target_link_libraries(rgbdslam_preprocess PRIVATE hwy::hwy)
# Highway kernels include themselves by a path below src/ (HWY_TARGET_INCLUDE); no FMA contraction, so the
# vector kernels stay bit-identical to the scalar ones.
target_include_directories(rgbdslam_preprocess PRIVATE ${PROJECT_SOURCE_DIR}/src)
set_source_files_properties(preprocess_simd.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
