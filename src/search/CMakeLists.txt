# Nearest-neighbour search (seed 000 Sect. 3.3, 4.2): brute force, k-d tree (nanoflann, header-only Debian
# package libnanoflann-dev), exact and approximate random ball cover.
rgbdslam_add_module(search
  SOURCES nearest_neighbour.cpp kdtree.cpp random_ball_cover.cpp nearest_kernel.cpp
  DEPS rgbdslam_core)
# Every distance kernel (portable, AVX-512) must round alike: no fused multiply-add anywhere in the module.
target_compile_options(rgbdslam_search PRIVATE -ffp-contract=off)
