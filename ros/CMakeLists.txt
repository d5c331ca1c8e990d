# rgbdslam_node, the ROS 1 wrapper: built when cmake/Robot.cmake finds the ROS development packages.
# The ROS half is C++17 (ROS 1's message headers do not compile as C++20); node_core.cpp, which drives the Slam
# facade, is C++20 like the rest of the project and has a ROS-free header.
add_library(rgbdslam_node_core STATIC node_core.cpp)
target_link_libraries(rgbdslam_node_core PUBLIC rgbdslam_pipeline Threads::Threads)
rgbdslam_set_warnings(rgbdslam_node_core)

add_executable(rgbdslam_node rgbdslam_node.cpp)
set_target_properties(rgbdslam_node PROPERTIES CXX_STANDARD 17)
target_link_libraries(rgbdslam_node PRIVATE rgbdslam_node_core rgbdslam_dep_roscpp)
rgbdslam_set_warnings(rgbdslam_node)

# A ROS package in the build tree for roslaunch (ROS_PACKAGE_PATH=build/ros_package).
set(RGBDSLAM_ROS_PACKAGE_DIR ${CMAKE_BINARY_DIR}/ros_package/rgbdslam)
configure_file(package.xml ${RGBDSLAM_ROS_PACKAGE_DIR}/package.xml COPYONLY)
configure_file(launch/rgbdslam.launch ${RGBDSLAM_ROS_PACKAGE_DIR}/launch/rgbdslam.launch COPYONLY)
add_custom_command(TARGET rgbdslam_node POST_BUILD
  COMMAND ${CMAKE_COMMAND} -E create_symlink $<TARGET_FILE:rgbdslam_node> ${RGBDSLAM_ROS_PACKAGE_DIR}/rgbdslam_node)
