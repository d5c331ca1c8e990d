rgbdslam_add_module(backend
  SOURCES pose_graph.cpp submap.cpp slam_backend.cpp tsdf_submap_model.cpp diagnostics.cpp
  DEPS rgbdslam_mapping rgbdslam_registration rgbdslam_preprocess rgbdslam_io Ceres::ceres Threads::Threads nlohmann_json::nlohmann_json spdlog::spdlog)
