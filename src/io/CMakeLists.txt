rgbdslam_add_module(io
  SOURCES file_io.cpp output_folder.cpp trajectory.cpp ply.cpp image_io.cpp dataset.cpp camera_yaml.cpp frame_source.cpp
  DEPS rgbdslam_core opencv_core opencv_imgcodecs opencv_imgproc yaml-cpp nlohmann_json::nlohmann_json)
