// rgbdslam_node: the ROS 1 wrapper (seed 002 ships one that publishes the map). C++17, see node_core.h.
//
// Subscribes (remap them in the launch file):  depth (sensor_msgs/Image, 32FC1 m or 16UC1 mm), rgb
//   (sensor_msgs/Image, rgb8/bgr8), camera_info (sensor_msgs/CameraInfo), joined by an approximate-time
//   synchroniser (message_filters, ~sync_slop s, ~sync_queue messages).
// Publishes: tf ~map_frame -> camera frame (~camera_frame, default the depth image's frame_id), ~odom
//   (nav_msgs/Odometry), ~path (nav_msgs/Path), ~map_cloud (sensor_msgs/PointCloud2, every ~cloud_period s).
// Services: ~save_mesh (std_srvs/Trigger, writes ~mesh_path), ~reset (std_srvs/Trigger).
// Parameters: ~config_file (a `rgbdslam run` YAML file) and ~config (a dictionary with the same keys, applied on
//   top of the file), ~queue_size (frames waiting for the worker; newer ones are dropped and counted).
#include <geometry_msgs/TransformStamped.h>
#include <message_filters/subscriber.h>
#include <message_filters/sync_policies/approximate_time.h>
#include <message_filters/synchronizer.h>
#include <nav_msgs/Odometry.h>
#include <nav_msgs/Path.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <sensor_msgs/PointCloud2.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/transform_broadcaster.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <mutex>
#include <sstream>

#include "node_core.h"

namespace {

/// An XmlRpc parameter tree as YAML flow text (the `rgbdslam run` configuration keys).
std::string toYaml(XmlRpc::XmlRpcValue& v) {
  std::ostringstream out;
  out.precision(17);
  switch (v.getType()) {
    case XmlRpc::XmlRpcValue::TypeBoolean: out << (static_cast<bool>(v) ? "true" : "false"); break;
    case XmlRpc::XmlRpcValue::TypeInt: out << static_cast<int>(v); break;
    case XmlRpc::XmlRpcValue::TypeDouble: out << static_cast<double>(v); break;
    case XmlRpc::XmlRpcValue::TypeString: {
      std::string s = static_cast<std::string>(v), quoted = "\"";
      for (char c : s) quoted += (c == '"' || c == '\\') ? std::string("\\") + c : std::string(1, c);
      out << quoted << "\"";
      break;
    }
    case XmlRpc::XmlRpcValue::TypeArray: {
      out << "[";
      for (int i = 0; i < v.size(); ++i) out << (i ? ", " : "") << toYaml(v[i]);
      out << "]";
      break;
    }
    case XmlRpc::XmlRpcValue::TypeStruct: {
      out << "{";
      bool first = true;
      for (auto& kv : v) {
        out << (first ? "" : ", ") << kv.first << ": " << toYaml(kv.second);
        first = false;
      }
      out << "}";
      break;
    }
    default: throw std::runtime_error("unsupported parameter type in ~config");
  }
  return out.str();
}

class Node {
 public:
  Node(ros::NodeHandle& nh, ros::NodeHandle& pnh) : pnh_(pnh) {
    pnh.param<std::string>("map_frame", map_frame_, "map");
    pnh.param<std::string>("camera_frame", camera_frame_, "");
    pnh.param<std::string>("mesh_path", mesh_path_, "rgbdslam_mesh.ply");
    pnh.param("cloud_period", cloud_period_, 5.0);
    int queue_size = 4, sync_queue = 10;
    pnh.param("queue_size", queue_size, 4);
    pnh.param("sync_queue", sync_queue, 10);
    double slop = 0.02;
    pnh.param("sync_slop", slop, 0.02);

    // ROS parameters -> the YAML configuration: ~config_file, then the ~config dictionary on top of it.
    std::vector<std::pair<std::string, std::string>> documents;
    std::string config_file;
    if (pnh.getParam("config_file", config_file) && !config_file.empty()) {
      std::ifstream f(config_file);
      if (!f) throw std::runtime_error("~config_file " + config_file + " not found or unreadable");
      std::stringstream ss;
      ss << f.rdbuf();
      documents.emplace_back(ss.str(), config_file);
    }
    XmlRpc::XmlRpcValue config;
    if (pnh.getParam("config", config)) {
      if (config.getType() != XmlRpc::XmlRpcValue::TypeStruct)
        throw std::runtime_error("~config must be a dictionary of `rgbdslam run` configuration keys");
      documents.emplace_back(toYaml(config), pnh.resolveName("config"));
    }
    core_ = std::make_unique<rgbdslam::node::Core>(documents, static_cast<std::size_t>(std::max(1, queue_size)));

    odom_pub_ = pnh.advertise<nav_msgs::Odometry>("odom", 100);
    path_pub_ = pnh.advertise<nav_msgs::Path>("path", 10, true);
    cloud_pub_ = pnh.advertise<sensor_msgs::PointCloud2>("map_cloud", 1, true);
    save_srv_ = pnh.advertiseService("save_mesh", &Node::saveMesh, this);
    reset_srv_ = pnh.advertiseService("reset", &Node::reset, this);

    depth_sub_.subscribe(nh, "depth", 5);
    rgb_sub_.subscribe(nh, "rgb", 5);
    info_sub_.subscribe(nh, "camera_info", 5);
    sync_ = std::make_unique<Sync>(Policy(sync_queue), depth_sub_, rgb_sub_, info_sub_);
    sync_->setMaxIntervalDuration(ros::Duration(slop));
    sync_->registerCallback(&Node::onFrame, this);
    core_->onPose([this](const rgbdslam::node::Pose& p) { publishPose(p); });
    if (cloud_period_ > 0) cloud_timer_ = nh.createTimer(ros::Duration(cloud_period_), &Node::publishCloud, this);
    stats_timer_ = nh.createTimer(ros::Duration(1.0), [this](const ros::TimerEvent&) { logStats(++ticks_ % 5 == 0); });
    ROS_INFO("rgbdslam_node: waiting for %s, %s, %s (map frame %s, queue %d, slop %.3f s)",
             depth_sub_.getTopic().c_str(), rgb_sub_.getTopic().c_str(), info_sub_.getTopic().c_str(),
             map_frame_.c_str(), queue_size, slop);
  }

  ~Node() {
    core_->stop();
    logStats();
  }

 private:
  using Policy = message_filters::sync_policies::ApproximateTime<sensor_msgs::Image, sensor_msgs::Image,
                                                                 sensor_msgs::CameraInfo>;
  using Sync = message_filters::Synchronizer<Policy>;

  void onFrame(const sensor_msgs::ImageConstPtr& depth, const sensor_msgs::ImageConstPtr& rgb,
               const sensor_msgs::CameraInfoConstPtr& info) {
    if (!core_->started()) {
      rgbdslam::node::Camera c;
      c.width = static_cast<int>(info->width);
      c.height = static_cast<int>(info->height);
      c.fx = info->K[0];
      c.fy = info->K[4];
      c.cx = info->K[2];
      c.cy = info->K[5];
      for (std::size_t i = 0; i < std::min<std::size_t>(5, info->D.size()); ++i) c.distortion[i] = info->D[i];
      try {
        core_->start(c);
      } catch (const std::exception& e) {
        ROS_FATAL("rgbdslam_node: %s", e.what());
        ros::shutdown();
        return;
      }
      if (camera_frame_.empty()) camera_frame_ = depth->header.frame_id.empty() ? "camera" : depth->header.frame_id;
      ROS_INFO("rgbdslam_node: camera %dx%d fx %.2f fy %.2f, tracker %s, publishing %s -> %s", c.width, c.height,
               c.fx, c.fy, core_->trackerName().c_str(), map_frame_.c_str(), camera_frame_.c_str());
    }
    rgbdslam::node::Frame f;
    f.stamp = rgb->header.stamp.toSec();  // the trajectory is reported at colour stamps, as for folders
    f.width = static_cast<int>(depth->width);
    f.height = static_cast<int>(depth->height);
    if (!convertDepth(*depth, f) || !convertColour(*rgb, f)) return;
    core_->push(std::move(f));
  }

  bool convertDepth(const sensor_msgs::Image& m, rgbdslam::node::Frame& f) {
    const std::size_t n = static_cast<std::size_t>(m.width) * m.height;
    f.depth.assign(n, 0.0f);
    const bool mm = m.encoding == "16UC1" || m.encoding == "mono16";
    if (m.encoding != "32FC1" && !mm) {
      ROS_ERROR_THROTTLE(5, "rgbdslam_node: depth encoding '%s' on %s; expected 32FC1 or 16UC1", m.encoding.c_str(),
                         depth_sub_.getTopic().c_str());
      return false;
    }
    const std::size_t bpp = mm ? 2 : 4;
    if (m.step < m.width * bpp || m.data.size() < static_cast<std::size_t>(m.step) * m.height) return false;
    for (std::uint32_t v = 0; v < m.height; ++v) {
      const std::uint8_t* src = m.data.data() + static_cast<std::size_t>(v) * m.step;
      float* dst = f.depth.data() + static_cast<std::size_t>(v) * m.width;
      for (std::uint32_t u = 0; u < m.width; ++u) {
        if (mm) {
          std::uint16_t raw;
          std::memcpy(&raw, src + 2 * u, 2);
          if (m.is_bigendian) raw = static_cast<std::uint16_t>(raw << 8 | raw >> 8);
          dst[u] = raw * 0.001f;
        } else {
          float d;
          std::memcpy(&d, src + 4 * u, 4);
          dst[u] = std::isfinite(d) && d > 0.0f ? d : 0.0f;
        }
      }
    }
    return true;
  }

  bool convertColour(const sensor_msgs::Image& m, rgbdslam::node::Frame& f) {
    if (m.width != static_cast<std::uint32_t>(f.width) || m.height != static_cast<std::uint32_t>(f.height)) {
      ROS_ERROR_THROTTLE(5, "rgbdslam_node: colour %ux%u, depth %dx%d: not registered", m.width, m.height, f.width,
                         f.height);
      return false;
    }
    const bool bgr = m.encoding == "bgr8";
    if (m.encoding != "rgb8" && !bgr) {
      ROS_ERROR_THROTTLE(5, "rgbdslam_node: colour encoding '%s'; expected rgb8 or bgr8", m.encoding.c_str());
      return false;
    }
    if (m.step < m.width * 3 || m.data.size() < static_cast<std::size_t>(m.step) * m.height) return false;
    f.rgb.resize(static_cast<std::size_t>(m.width) * m.height * 3);
    for (std::uint32_t v = 0; v < m.height; ++v) {
      const std::uint8_t* src = m.data.data() + static_cast<std::size_t>(v) * m.step;
      std::uint8_t* dst = f.rgb.data() + static_cast<std::size_t>(v) * m.width * 3;
      for (std::uint32_t u = 0; u < m.width; ++u, src += 3, dst += 3) {
        dst[0] = bgr ? src[2] : src[0];
        dst[1] = src[1];
        dst[2] = bgr ? src[0] : src[2];
      }
    }
    return true;
  }

  void publishPose(const rgbdslam::node::Pose& p) {  // worker thread; roscpp publishers are thread-safe
    const ros::Time stamp(p.stamp);
    geometry_msgs::TransformStamped tf;
    tf.header.stamp = stamp;
    tf.header.frame_id = map_frame_;
    tf.child_frame_id = camera_frame_;
    tf.transform.translation.x = p.t[0];
    tf.transform.translation.y = p.t[1];
    tf.transform.translation.z = p.t[2];
    tf.transform.rotation.x = p.q[0];
    tf.transform.rotation.y = p.q[1];
    tf.transform.rotation.z = p.q[2];
    tf.transform.rotation.w = p.q[3];
    tf_.sendTransform(tf);
    nav_msgs::Odometry odom;
    odom.header = tf.header;
    odom.child_frame_id = camera_frame_;
    odom.pose.pose.position.x = p.t[0];
    odom.pose.pose.position.y = p.t[1];
    odom.pose.pose.position.z = p.t[2];
    odom.pose.pose.orientation = tf.transform.rotation;
    if (!p.tracked) odom.pose.covariance[0] = -1;  // tracking failed: the motion model's pose
    odom_pub_.publish(odom);
    geometry_msgs::PoseStamped ps;
    ps.header = tf.header;
    ps.pose = odom.pose.pose;
    std::lock_guard<std::mutex> lock(path_mutex_);
    path_.header = tf.header;
    path_.poses.push_back(ps);
    path_pub_.publish(path_);
  }

  void publishCloud(const ros::TimerEvent&) {
    if (!core_->started() || cloud_pub_.getNumSubscribers() == 0) return;
    std::vector<std::array<float, 3>> xyz;
    std::vector<std::array<std::uint8_t, 3>> rgb;
    core_->mapCloud(xyz, rgb);
    sensor_msgs::PointCloud2 cloud;
    cloud.header.stamp = ros::Time::now();
    cloud.header.frame_id = map_frame_;
    cloud.height = 1;
    cloud.width = static_cast<std::uint32_t>(xyz.size());
    cloud.is_bigendian = false;
    cloud.is_dense = true;
    cloud.point_step = 16;
    cloud.row_step = cloud.point_step * cloud.width;
    const char* names[] = {"x", "y", "z", "rgb"};
    for (int i = 0; i < 4; ++i) {
      sensor_msgs::PointField field;
      field.name = names[i];
      field.offset = 4 * i;
      field.datatype = sensor_msgs::PointField::FLOAT32;  // rgb packed in a float, as PCL writes it
      field.count = 1;
      cloud.fields.push_back(field);
    }
    cloud.data.resize(static_cast<std::size_t>(cloud.row_step));
    for (std::size_t i = 0; i < xyz.size(); ++i) {
      std::uint8_t* p = cloud.data.data() + i * 16;
      std::memcpy(p, xyz[i].data(), 12);
      const std::uint32_t packed = static_cast<std::uint32_t>(rgb[i][0]) << 16 |
                                   static_cast<std::uint32_t>(rgb[i][1]) << 8 | rgb[i][2];
      std::memcpy(p + 12, &packed, 4);
    }
    cloud_pub_.publish(cloud);
  }

  bool saveMesh(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
    res.success = core_->saveMesh(mesh_path_, res.message);
    return true;
  }

  bool reset(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
    core_->reset();
    std::lock_guard<std::mutex> lock(path_mutex_);
    path_.poses.clear();
    res.success = true;
    res.message = "map and trajectory cleared";
    return true;
  }

  void logStats(bool print = true) {
    const rgbdslam::node::Stats s = core_->stats();
    if (print)
      ROS_INFO("rgbdslam_node: %zu frames received, %zu processed, %zu dropped (queue full), %zu tracking failures",
             s.received, s.processed, s.dropped, s.tracking_failures);
    pnh_.setParam("stats/received", static_cast<int>(s.received));
    pnh_.setParam("stats/processed", static_cast<int>(s.processed));
    pnh_.setParam("stats/dropped", static_cast<int>(s.dropped));
  }

  ros::NodeHandle pnh_;
  std::string map_frame_, camera_frame_, mesh_path_;
  double cloud_period_ = 5.0;
  unsigned ticks_ = 0;
  std::unique_ptr<rgbdslam::node::Core> core_;
  ros::Publisher odom_pub_, path_pub_, cloud_pub_;
  ros::ServiceServer save_srv_, reset_srv_;
  ros::Timer cloud_timer_, stats_timer_;
  message_filters::Subscriber<sensor_msgs::Image> depth_sub_, rgb_sub_;
  message_filters::Subscriber<sensor_msgs::CameraInfo> info_sub_;
  std::unique_ptr<Sync> sync_;
  tf2_ros::TransformBroadcaster tf_;
  std::mutex path_mutex_;
  nav_msgs::Path path_;
};

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "rgbdslam_node");
  ros::NodeHandle nh, pnh("~");
  try {
    Node node(nh, pnh);
    ros::AsyncSpinner spinner(2);  // callbacks and the cloud timer; the worker thread runs the tracker
    spinner.start();
    ros::waitForShutdown();
  } catch (const std::exception& e) {
    ROS_FATAL("rgbdslam_node: %s", e.what());
    return 2;
  }
  return 0;
}
