# Nearest-neighbour search (seed 000 Sect. 3.3, 4.2): brute force, k-d tree (nanoflann, header-only Debian
# package libnanoflann-dev), exact and approximate random ball cover.
rgbdslam_add_module(search
  SOURCES nearest_neighbour.cpp kdtree.cpp random_ball_cover.cpp nearest_kernel.cpp nearest_kernel_hwy.cpp
  DEPS rgbdslam_core)
# The Highway kernels re-include themselves once per target (HWY_TARGET_INCLUDE is found on this path).
target_include_directories(rgbdslam_search PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(rgbdslam_search PRIVATE hwy::hwy)
# Every distance kernel (portable, SSE4, AVX2, AVX-512) must round alike: no fused multiply-add anywhere in the module.
target_compile_options(rgbdslam_search PRIVATE -ffp-contract=off)
