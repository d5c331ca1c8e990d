// C++17: see ros_bag_raw.h.
#include "ros_bag_raw.h"

#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <std_msgs/Header.h>

#include <cmath>
#include <stdexcept>

namespace rgbdslam::rosraw {
namespace {

/// The first field of every stamped message: reading just this skips decoding the pixels.
struct HeaderOnly {
  std_msgs::Header header;
};

}  // namespace
}  // namespace rgbdslam::rosraw

namespace ros::message_traits {
template <>
struct MD5Sum<rgbdslam::rosraw::HeaderOnly> {
  static const char* value() { return "*"; }  // rosbag's wildcard: any message type instantiates
  static const char* value(const rgbdslam::rosraw::HeaderOnly&) { return value(); }
};
template <>
struct DataType<rgbdslam::rosraw::HeaderOnly> {
  static const char* value() { return "*"; }
  static const char* value(const rgbdslam::rosraw::HeaderOnly&) { return value(); }
};
template <>
struct Definition<rgbdslam::rosraw::HeaderOnly> {
  static const char* value() { return ""; }
  static const char* value(const rgbdslam::rosraw::HeaderOnly&) { return value(); }
};
}  // namespace ros::message_traits

namespace ros::serialization {
template <>
struct Serializer<rgbdslam::rosraw::HeaderOnly> {
  template <typename Stream>
  static void read(Stream& stream, rgbdslam::rosraw::HeaderOnly& m) {
    stream.next(m.header);  // the rest of the message is left unread
  }
};
}  // namespace ros::serialization

namespace rgbdslam::rosraw {
namespace {

double toSeconds(const ros::Time& t) { return t.sec + t.nsec * 1e-9; }

ros::Time fromSeconds(double s) {
  const double sec = std::floor(s);
  auto nsec = static_cast<std::int64_t>(std::llround((s - sec) * 1e9));
  auto isec = static_cast<std::int64_t>(sec);
  if (nsec >= 1000000000) ++isec, nsec -= 1000000000;
  return ros::Time(static_cast<std::uint32_t>(isec), static_cast<std::uint32_t>(nsec));
}

}  // namespace

struct BagReader::Impl {
  rosbag::Bag bag;
  std::vector<rosbag::MessageInstance> messages;  ///< positions (index entries), not data
};

BagReader::BagReader(const std::string& path) : impl_(std::make_unique<Impl>()) {
  impl_->bag.open(path, rosbag::bagmode::Read);  // throws rosbag::BagException (a std::runtime_error)
}

BagReader::~BagReader() = default;

std::map<std::string, std::string> BagReader::topics() const {
  std::map<std::string, std::string> out;
  rosbag::View all(impl_->bag);
  for (const rosbag::ConnectionInfo* c : all.getConnections()) out[c->topic] = c->datatype;
  return out;
}

std::optional<CameraInfo> BagReader::firstCameraInfo(const std::string& topic) const {
  rosbag::View view(impl_->bag, rosbag::TopicQuery(topic));
  for (const rosbag::MessageInstance& m : view) {
    const auto msg = m.instantiate<sensor_msgs::CameraInfo>();
    if (!msg) continue;
    CameraInfo info;
    info.stamp = toSeconds(msg->header.stamp);
    info.frame_id = msg->header.frame_id;
    info.width = msg->width;
    info.height = msg->height;
    info.distortion_model = msg->distortion_model;
    info.D = msg->D;
    for (int i = 0; i < 9; ++i) info.K[i] = msg->K[i];
    return info;
  }
  return std::nullopt;
}

void BagReader::scanStamps(const std::string& topic_a, const std::string& topic_b,
                           const std::function<void(bool, double, std::size_t)>& visit) {
  rosbag::View view(impl_->bag, rosbag::TopicQuery(std::vector<std::string>{topic_a, topic_b}));
  for (const rosbag::MessageInstance& m : view) {
    const auto h = m.instantiate<HeaderOnly>();
    if (!h) continue;
    impl_->messages.push_back(m);
    visit(m.getTopic() == topic_a, toSeconds(h->header.stamp), impl_->messages.size() - 1);
  }
}

Image BagReader::readImage(std::size_t handle) const {
  const auto msg = impl_->messages.at(handle).instantiate<sensor_msgs::Image>();
  if (!msg) throw std::runtime_error("message on " + impl_->messages.at(handle).getTopic() + " is not a sensor_msgs/Image");
  Image image;
  image.stamp = toSeconds(msg->header.stamp);
  image.frame_id = msg->header.frame_id;
  image.width = msg->width;
  image.height = msg->height;
  image.step = msg->step;
  image.encoding = msg->encoding;
  image.bigendian = msg->is_bigendian != 0;
  image.data = msg->data;
  return image;
}

struct BagWriter::Impl {
  rosbag::Bag bag;
  bool open = false;
};

BagWriter::BagWriter(const std::string& path) : impl_(std::make_unique<Impl>()) {
  impl_->bag.open(path, rosbag::bagmode::Write);
  impl_->open = true;
}

BagWriter::~BagWriter() {
  try {
    close();
  } catch (...) {
  }
}

void BagWriter::close() {
  if (!impl_->open) return;
  impl_->open = false;
  impl_->bag.close();
}

void BagWriter::write(const std::string& topic, const Image& image, std::uint32_t seq) {
  sensor_msgs::Image msg;
  msg.header.seq = seq;
  msg.header.stamp = fromSeconds(image.stamp);
  msg.header.frame_id = image.frame_id;
  msg.width = image.width;
  msg.height = image.height;
  msg.step = image.step;
  msg.encoding = image.encoding;
  msg.is_bigendian = image.bigendian ? 1 : 0;
  msg.data = image.data;
  impl_->bag.write(topic, msg.header.stamp, msg);  // record time = header stamp, as the TUM bags have it
}

void BagWriter::write(const std::string& topic, const CameraInfo& info, std::uint32_t seq) {
  sensor_msgs::CameraInfo msg;
  msg.header.seq = seq;
  msg.header.stamp = fromSeconds(info.stamp);
  msg.header.frame_id = info.frame_id;
  msg.width = info.width;
  msg.height = info.height;
  msg.distortion_model = info.distortion_model;
  msg.D = info.D;
  for (int i = 0; i < 9; ++i) msg.K[i] = info.K[i];
  msg.R = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  msg.P = {info.K[0], 0, info.K[2], 0, 0, info.K[4], info.K[5], 0, 0, 0, 1, 0};
  impl_->bag.write(topic, msg.header.stamp, msg);
}

}  // namespace rgbdslam::rosraw
