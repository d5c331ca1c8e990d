# Nearest-neighbour search (seed 000 Sect. 3.3, 4.2): brute force, k-d tree (nanoflann, header-only Debian
# package libnanoflann-dev), exact and approximate random ball cover.
rgbdslam_add_module(search
  SOURCES nearest_neighbour.cpp kdtree.cpp random_ball_cover.cpp
  DEPS rgbdslam_core)
