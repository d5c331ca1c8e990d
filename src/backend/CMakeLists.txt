rgbdslam_add_module(backend
  SOURCES pose_graph.cpp submap.cpp slam_backend.cpp
  DEPS rgbdslam_registration rgbdslam_preprocess rgbdslam_io Ceres::ceres Threads::Threads nlohmann_json::nlohmann_json spdlog::spdlog)
