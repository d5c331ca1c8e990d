rgbdslam_add_module(mapping
  SOURCES block_hash.cpp tsdf_volume.cpp voxel_memory.cpp raycast.cpp marching_cubes.cpp integrate_simd.cpp
          raycast_simd.cpp
  DEPS rgbdslam_preprocess rgbdslam_io rgbdslam_core TBB::tbb)
target_link_libraries(rgbdslam_mapping PRIVATE hwy::hwy)
# Highway kernels include themselves by a path below src/ (HWY_TARGET_INCLUDE); no FMA contraction, so the
# vector kernels stay bit-identical to the scalar ones.
target_include_directories(rgbdslam_mapping PRIVATE ${PROJECT_SOURCE_DIR}/src)
set_source_files_properties(integrate_simd.cpp raycast_simd.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
