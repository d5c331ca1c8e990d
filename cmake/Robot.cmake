# Optional robot-side dependencies (Debian 12 packages, installed by scripts/setup.sh). Each one that is found
# becomes an interface target; what is missing only switches its feature off (bags, the ROS node, live sensors).
#   rgbdslam_dep_rosbag    ROS 1 bag files (librosbag-storage-dev via librosbag-dev, libsensor-msgs-dev)
#   rgbdslam_dep_roscpp    the ROS 1 node (libroscpp-dev, libmessage-filters-dev, libtf2-ros-dev, libnav-msgs-dev,
#                          libstd-srvs-dev)
#   rgbdslam_dep_freenect  Kinect v1 through libfreenect (libfreenect-dev)
#   rgbdslam_dep_openni2   OpenNI2 devices (libopenni2-dev)
option(RGBDSLAM_WITH_ROS "Build ROS bag support and the ROS 1 node when the ROS packages are installed" ON)
option(RGBDSLAM_WITH_LIVE "Build the libfreenect and OpenNI2 sources when their packages are installed" ON)

function(_rgbdslam_find_libs out)
  set(libs "")
  foreach(name ${ARGN})
    find_library(RGBDSLAM_LIB_${name} NAMES ${name})
    if(NOT RGBDSLAM_LIB_${name})
      set(${out} "" PARENT_SCOPE)
      return()
    endif()
    list(APPEND libs ${RGBDSLAM_LIB_${name}})
  endforeach()
  set(${out} "${libs}" PARENT_SCOPE)
endfunction()

set(RGBDSLAM_HAVE_ROSBAG OFF)
set(RGBDSLAM_HAVE_ROSCPP OFF)
if(RGBDSLAM_WITH_ROS)
  find_path(RGBDSLAM_ROSBAG_INCLUDE rosbag/bag.h)
  find_path(RGBDSLAM_SENSOR_MSGS_INCLUDE sensor_msgs/Image.h)
  # rosbag/bag.h includes pluginlib (Debian ships its headers one level down, ament style) and class_loader.
  find_path(RGBDSLAM_PLUGINLIB_INCLUDE pluginlib/class_loader.hpp PATH_SUFFIXES pluginlib)
  find_path(RGBDSLAM_CLASS_LOADER_INCLUDE class_loader/class_loader.hpp PATH_SUFFIXES class_loader)
  find_path(RGBDSLAM_RCPPUTILS_INCLUDE rcpputils/shared_library.hpp PATH_SUFFIXES rcpputils)
  find_path(RGBDSLAM_RCUTILS_INCLUDE rcutils/types.h PATH_SUFFIXES rcutils)
  find_path(RGBDSLAM_AMENT_INDEX_INCLUDE ament_index_cpp/get_resource.hpp PATH_SUFFIXES ament_index_cpp)
  _rgbdslam_find_libs(RGBDSLAM_ROSBAG_LIBS rosbag_storage roslz4 roscpp_serialization rostime cpp_common
                      console_bridge boost_filesystem boost_system)
  if(RGBDSLAM_ROSBAG_INCLUDE AND RGBDSLAM_SENSOR_MSGS_INCLUDE AND RGBDSLAM_PLUGINLIB_INCLUDE
     AND RGBDSLAM_CLASS_LOADER_INCLUDE AND RGBDSLAM_RCPPUTILS_INCLUDE AND RGBDSLAM_RCUTILS_INCLUDE
     AND RGBDSLAM_AMENT_INDEX_INCLUDE AND RGBDSLAM_ROSBAG_LIBS)
    add_library(rgbdslam_dep_rosbag INTERFACE)
    target_include_directories(rgbdslam_dep_rosbag SYSTEM INTERFACE ${RGBDSLAM_ROSBAG_INCLUDE}
                               ${RGBDSLAM_PLUGINLIB_INCLUDE} ${RGBDSLAM_CLASS_LOADER_INCLUDE}
                               ${RGBDSLAM_RCPPUTILS_INCLUDE} ${RGBDSLAM_RCUTILS_INCLUDE} ${RGBDSLAM_AMENT_INDEX_INCLUDE})
    target_link_libraries(rgbdslam_dep_rosbag INTERFACE ${RGBDSLAM_ROSBAG_LIBS})
    set(RGBDSLAM_HAVE_ROSBAG ON)
  endif()
  find_path(RGBDSLAM_ROSCPP_INCLUDE ros/ros.h)
  find_path(RGBDSLAM_NODE_MSGS_INCLUDE NAMES nav_msgs/Odometry.h std_srvs/Trigger.h tf2_ros/transform_broadcaster.h
            message_filters/sync_policies/approximate_time.h)
  _rgbdslam_find_libs(RGBDSLAM_ROSCPP_LIBS tf2_ros tf2 message_filters roscpp rosconsole rosconsole_log4cxx
                      rosconsole_backend_interface xmlrpcpp roscpp_serialization rostime cpp_common boost_thread
                      boost_chrono boost_filesystem boost_system)
  if(RGBDSLAM_HAVE_ROSBAG AND RGBDSLAM_ROSCPP_INCLUDE AND RGBDSLAM_NODE_MSGS_INCLUDE AND RGBDSLAM_ROSCPP_LIBS)
    add_library(rgbdslam_dep_roscpp INTERFACE)
    target_include_directories(rgbdslam_dep_roscpp SYSTEM INTERFACE ${RGBDSLAM_ROSCPP_INCLUDE})
    target_link_libraries(rgbdslam_dep_roscpp INTERFACE ${RGBDSLAM_ROSCPP_LIBS} Threads::Threads)
    set(RGBDSLAM_HAVE_ROSCPP ON)
  endif()
endif()

set(RGBDSLAM_HAVE_FREENECT OFF)
set(RGBDSLAM_HAVE_OPENNI2 OFF)
if(RGBDSLAM_WITH_LIVE)
  find_path(RGBDSLAM_FREENECT_INCLUDE libfreenect.h PATH_SUFFIXES libfreenect)
  find_library(RGBDSLAM_FREENECT_LIB freenect)
  if(RGBDSLAM_FREENECT_INCLUDE AND RGBDSLAM_FREENECT_LIB)
    add_library(rgbdslam_dep_freenect INTERFACE)
    target_include_directories(rgbdslam_dep_freenect SYSTEM INTERFACE ${RGBDSLAM_FREENECT_INCLUDE})
    target_link_libraries(rgbdslam_dep_freenect INTERFACE ${RGBDSLAM_FREENECT_LIB} ${CMAKE_DL_LIBS})
    set(RGBDSLAM_HAVE_FREENECT ON)
  endif()
  find_path(RGBDSLAM_OPENNI2_INCLUDE OpenNI.h PATH_SUFFIXES openni2)
  find_library(RGBDSLAM_OPENNI2_LIB OpenNI2)
  if(RGBDSLAM_OPENNI2_INCLUDE AND RGBDSLAM_OPENNI2_LIB)
    add_library(rgbdslam_dep_openni2 INTERFACE)
    target_include_directories(rgbdslam_dep_openni2 SYSTEM INTERFACE ${RGBDSLAM_OPENNI2_INCLUDE})
    target_link_libraries(rgbdslam_dep_openni2 INTERFACE ${RGBDSLAM_OPENNI2_LIB})
    set(RGBDSLAM_HAVE_OPENNI2 ON)
  endif()
endif()
message(STATUS "rgbdslam optional sources: ROS bags ${RGBDSLAM_HAVE_ROSBAG}, ROS node ${RGBDSLAM_HAVE_ROSCPP}, "
               "libfreenect ${RGBDSLAM_HAVE_FREENECT}, OpenNI2 ${RGBDSLAM_HAVE_OPENNI2}")
