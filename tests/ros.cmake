# Bags, the ROS 1 node and live sensors (issue 14). Always built: each test skips with a reason when the packages it
# needs (cmake/Robot.cmake) are missing.
rgbdslam_add_test(test_ros_bag SOURCES test_ros_bag.cpp DEPS rgbdslam::io_sources rgbdslam::eval rgbdslam::io)
target_compile_definitions(test_ros_bag PRIVATE RGBDSLAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
rgbdslam_add_test(test_live SOURCES test_live.cpp DEPS rgbdslam::pipeline rgbdslam::io_sources rgbdslam::eval)
rgbdslam_add_test(test_ros_node SOURCES test_ros_node.cpp DEPS rgbdslam::eval rgbdslam::io)
target_compile_definitions(test_ros_node PRIVATE RGBDSLAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                           $<$<BOOL:${RGBDSLAM_HAVE_ROSCPP}>:RGBDSLAM_HAVE_ROSCPP=1>)
# The end-to-end tests run the binaries they need.
add_dependencies(test_ros_bag rgbdslam)
if(TARGET rgbdslam_node)
  add_dependencies(test_ros_node rgbdslam rgbdslam_node)
else()
  add_dependencies(test_ros_node rgbdslam)
endif()
# The node's worker and queue without ROS (built with the node).
if(TARGET rgbdslam_node_core)
  rgbdslam_add_test(test_node_core SOURCES test_node_core.cpp DEPS rgbdslam_node_core rgbdslam::synth)
endif()
