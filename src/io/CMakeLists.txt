rgbdslam_add_module(io
  SOURCES file_io.cpp output_folder.cpp trajectory.cpp ply.cpp image_io.cpp png_inflate.cpp png_filters_simd.cpp
          jpeg_turbo.cpp dataset.cpp camera_yaml.cpp frame_source.cpp
  DEPS rgbdslam_core opencv_core opencv_imgcodecs opencv_imgproc yaml-cpp nlohmann_json::nlohmann_json
       PkgConfig::RGBDSLAM_DEFLATE PkgConfig::RGBDSLAM_TURBOJPEG)
# The PNG row filters' Highway kernel (png_filters_simd.cpp) includes itself by a path below src/.
target_link_libraries(rgbdslam_io PRIVATE hwy::hwy)
target_include_directories(rgbdslam_io PRIVATE ${PROJECT_SOURCE_DIR}/src)
if(TARGET PkgConfig::RGBDSLAM_ISAL)
  target_link_libraries(rgbdslam_io PRIVATE PkgConfig::RGBDSLAM_ISAL)
  target_compile_definitions(rgbdslam_io PRIVATE RGBDSLAM_HAVE_ISAL=1)
endif()

# Sources beyond folders (bags, live sensors): each part is compiled only when its packages were found
# (cmake/Robot.cmake); source_factory.cpp and `rgbdslam convert` test the RGBDSLAM_HAVE_* definitions.
set(RGBDSLAM_IO_SOURCES_FILES live_common.cpp)
set(RGBDSLAM_IO_SOURCES_DEPS rgbdslam_io)
set(RGBDSLAM_IO_SOURCES_DEFS "")
if(RGBDSLAM_HAVE_ROSBAG)
  # ROS 1's message headers are C++17 only: the code that includes them is a library of its own.
  add_library(rgbdslam_rosbag_raw STATIC ros_bag_raw.cpp)
  set_target_properties(rgbdslam_rosbag_raw PROPERTIES CXX_STANDARD 17 POSITION_INDEPENDENT_CODE ON)
  target_link_libraries(rgbdslam_rosbag_raw PRIVATE rgbdslam_dep_rosbag)
  rgbdslam_set_warnings(rgbdslam_rosbag_raw)
  list(APPEND RGBDSLAM_IO_SOURCES_FILES bag_source.cpp)
  list(APPEND RGBDSLAM_IO_SOURCES_DEPS rgbdslam_rosbag_raw rgbdslam_dep_rosbag)
  list(APPEND RGBDSLAM_IO_SOURCES_DEFS RGBDSLAM_HAVE_ROSBAG=1)
endif()
if(RGBDSLAM_HAVE_FREENECT)
  list(APPEND RGBDSLAM_IO_SOURCES_FILES freenect_source.cpp)
  list(APPEND RGBDSLAM_IO_SOURCES_DEPS rgbdslam_dep_freenect)
  list(APPEND RGBDSLAM_IO_SOURCES_DEFS RGBDSLAM_HAVE_FREENECT=1)
endif()
if(RGBDSLAM_HAVE_OPENNI2)
  list(APPEND RGBDSLAM_IO_SOURCES_FILES openni2_source.cpp)
  list(APPEND RGBDSLAM_IO_SOURCES_DEPS rgbdslam_dep_openni2)
  list(APPEND RGBDSLAM_IO_SOURCES_DEFS RGBDSLAM_HAVE_OPENNI2=1)
endif()
rgbdslam_add_module(io_sources SOURCES ${RGBDSLAM_IO_SOURCES_FILES} DEPS ${RGBDSLAM_IO_SOURCES_DEPS})
target_compile_definitions(rgbdslam_io_sources PUBLIC ${RGBDSLAM_IO_SOURCES_DEFS})
