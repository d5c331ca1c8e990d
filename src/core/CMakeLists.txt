rgbdslam_add_module(core
  SOURCES se3.cpp camera.cpp interrupt.cpp
  DEPS Eigen3::Eigen TBB::tbb fmt::fmt spdlog::spdlog Threads::Threads)
