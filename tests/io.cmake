rgbdslam_add_test(test_io
  SOURCES test_io_dataset.cpp test_io_images.cpp test_io_ply.cpp test_io_hardening.cpp
  DEPS rgbdslam::io opencv_imgcodecs)
target_include_directories(test_io PRIVATE ${PROJECT_SOURCE_DIR}/src)  # the fast PNG reader (io/png_inflate.h)
