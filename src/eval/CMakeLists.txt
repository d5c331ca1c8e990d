rgbdslam_add_module(eval
  SOURCES tum_tools.cpp metrics.cpp svg_plot.cpp evaluate.cpp
  DEPS rgbdslam_io nlohmann_json::nlohmann_json)
