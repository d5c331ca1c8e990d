rgbdslam_add_module(io
  SOURCES trajectory.cpp ply.cpp image_io.cpp dataset.cpp camera_yaml.cpp frame_source.cpp
  DEPS rgbdslam_core opencv_core opencv_imgcodecs opencv_imgproc yaml-cpp)
