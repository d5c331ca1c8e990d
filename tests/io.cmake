rgbdslam_add_test(test_io
  SOURCES test_io_dataset.cpp test_io_images.cpp test_io_ply.cpp test_io_hardening.cpp
  DEPS rgbdslam::io opencv_imgcodecs)
