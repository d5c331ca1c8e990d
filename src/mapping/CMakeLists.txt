rgbdslam_add_module(mapping
  SOURCES block_hash.cpp tsdf_volume.cpp raycast.cpp marching_cubes.cpp
  DEPS rgbdslam_preprocess rgbdslam_io rgbdslam_core TBB::tbb)
