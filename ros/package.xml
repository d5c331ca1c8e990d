<?xml version="1.0"?>
<!-- Lets roslaunch find rgbdslam_node: the build copies this, launch/ and the node into build/ros_package/rgbdslam. -->
<package format="2">
  <name>rgbdslam</name>
  <version>0.1.0</version>
  <description>RGB-D SLAM (TSDF tracking, sub-maps, pose graph) as a ROS 1 node</description>
  <maintainer email="rgbdslam@localhost">rgbdslam</maintainer>
  <license>see the repository</license>
  <buildtool_depend>cmake</buildtool_depend>
  <depend>roscpp</depend>
  <depend>message_filters</depend>
  <depend>sensor_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>std_srvs</depend>
  <depend>tf2_ros</depend>
</package>
