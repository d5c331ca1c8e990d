# ICP-family registration over landmark sets (seed 000 Sect. 3.2/4.1, seed 003 Sect. III, GICP, NICP).
rgbdslam_add_module(registration
  SOURCES registration.cpp
  DEPS rgbdslam_search rgbdslam_preprocess)
