<!-- rgbdslam_node on a TUM-layout RGB-D camera: a Kinect through a driver, or `rosbag play` of a TUM bag.
     The build makes a ROS package of it in build/ros_package (package.xml, this file, the node):
       ROS_PACKAGE_PATH=$PWD/build/ros_package roslaunch rgbdslam rgbdslam.launch [config:=my.yaml] ...
     Topics, parameters and services: README.md, "The ROS 1 node". -->
<launch>
  <arg name="config" default="" doc="a `rgbdslam run` YAML configuration (see rgbdslam run --print-config)"/>
  <arg name="depth" default="/camera/depth/image" doc="sensor_msgs/Image, 32FC1 metres or 16UC1 millimetres"/>
  <arg name="rgb" default="/camera/rgb/image_color" doc="sensor_msgs/Image, rgb8 or bgr8"/>
  <arg name="camera_info" default="/camera/rgb/camera_info" doc="sensor_msgs/CameraInfo of the colour camera"/>
  <arg name="map_frame" default="map"/>
  <arg name="camera_frame" default="" doc="empty: the depth image's frame_id"/>
  <arg name="queue_size" default="4" doc="frames waiting for the tracker; newer ones are dropped and counted"/>
  <arg name="mesh_path" default="rgbdslam_mesh.ply" doc="where ~save_mesh writes the map"/>
  <arg name="cloud_period" default="5.0" doc="seconds between ~map_cloud messages (0: never)"/>

  <node name="rgbdslam_node" pkg="rgbdslam" type="rgbdslam_node" output="screen" required="true">
    <remap from="depth" to="$(arg depth)"/>
    <remap from="rgb" to="$(arg rgb)"/>
    <remap from="camera_info" to="$(arg camera_info)"/>
    <param name="config_file" value="$(arg config)"/>
    <param name="map_frame" value="$(arg map_frame)"/>
    <param name="camera_frame" value="$(arg camera_frame)"/>
    <param name="queue_size" value="$(arg queue_size)"/>
    <param name="mesh_path" value="$(arg mesh_path)"/>
    <param name="cloud_period" value="$(arg cloud_period)"/>
    <param name="sync_slop" value="0.02"/>
    <!-- Any `rgbdslam run` configuration key, as a dictionary applied on top of config_file, e.g.
    <rosparam param="config">{tracker: {name: tsdf}, backend: {enabled: false}}</rosparam> -->
  </node>
</launch>
