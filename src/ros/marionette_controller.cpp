#include "marionette_morph/ros/marionette_controller.hpp"

#include <geometry_msgs/TransformStamped.h>
#include <visualization_msgs/MarkerArray.h>

#include <cmath>

#include "marionette_morph/StringSetpoints.h"
#include "marionette_morph/ros/conversions.hpp"

namespace marionette_morph {

namespace {
std_msgs::ColorRGBA color(float r, float g, float b, float a = 1.0f) {
  std_msgs::ColorRGBA c;
  c.r = r;
  c.g = g;
  c.b = b;
  c.a = a;
  return c;
}

visualization_msgs::Marker marker(const std::string& frame, const ros::Time& stamp, const std::string& ns, int type,
                                  double scale, const std_msgs::ColorRGBA& c) {
  visualization_msgs::Marker m;
  m.header.frame_id = frame;
  m.header.stamp = stamp;
  m.ns = ns;
  m.id = 0;
  m.type = type;
  m.action = visualization_msgs::Marker::ADD;
  m.pose.orientation.w = 1.0;
  m.scale.x = m.scale.y = m.scale.z = scale;
  m.color = c;
  return m;
}
}  // namespace

MarionetteController::MarionetteController(ros::NodeHandle nh, ros::NodeHandle private_nh)
    : nh_(nh), private_nh_(private_nh) {
  private_nh_.param("rate", rate_, rate_);
  private_nh_.param("loop", loop_, loop_);
  private_nh_.param("autostart", autostart_, autostart_);
  private_nh_.param("show_source", show_source_, show_source_);
  private_nh_.param("source_offset", source_offset_, source_offset_);
  if (!(rate_ > 0) || !std::isfinite(rate_)) throw MorphError(private_nh_.resolveName("rate") + ": must be > 0 (Hz)");
  if (source_offset_.size() != 3) throw MorphError(private_nh_.resolveName("source_offset") + ": must be [x, y, z]");
  joint_pub_ = nh_.advertise<sensor_msgs::JointState>("joint_states", 10);
  setpoint_pub_ = private_nh_.advertise<StringSetpoints>("string_setpoints", 10);
  marker_pub_ = private_nh_.advertise<visualization_msgs::MarkerArray>("markers", 2);
  state_pub_ = private_nh_.advertise<PerformanceState>("state", 1, true);
  trajectory_sub_ = nh_.subscribe("admissible_trajectory", 1, &MarionetteController::onTrajectory, this);
  strings_sub_ = nh_.subscribe("string_setpoints", 1, &MarionetteController::onStrings, this);
  skeleton_sub_ = nh_.subscribe("source_skeleton", 1, &MarionetteController::onSkeleton, this);
  start_srv_ = private_nh_.advertiseService("start", &MarionetteController::onStart, this);
  stop_srv_ = private_nh_.advertiseService("stop", &MarionetteController::onStop, this);
  timer_ = nh_.createTimer(ros::Duration(1.0 / rate_), &MarionetteController::onTimer, this);
  publishState();
}

void MarionetteController::onTrajectory(const trajectory_msgs::JointTrajectory::ConstPtr& msg) {
  trajectory_ = msg;
  tryLoad();
}

void MarionetteController::onStrings(const StringTrajectory::ConstPtr& msg) {
  strings_ = msg;
  tryLoad();
}

void MarionetteController::onSkeleton(const SkeletonTrajectory::ConstPtr& msg) {
  skeleton_ = msg;
  tryLoad();
}

void MarionetteController::tryLoad() {
  if (!trajectory_ || !strings_ || trajectory_->header.stamp != strings_->header.stamp) return;
  const ros::Time stamp = trajectory_->header.stamp;
  const bool with_skeleton = skeleton_ && skeleton_->header.stamp == stamp;
  const bool reload = performance_ && loaded_stamp_ == stamp;  // same result, maybe now with its skeleton
  if (reload && (performance_->hasSkeleton() || !with_skeleton)) return;
  try {
    performance_.emplace(*trajectory_, *strings_, with_skeleton ? skeleton_.get() : nullptr);
  } catch (const std::exception& e) {
    ROS_ERROR("marionette_controller: performance refused: %s", e.what());
    performance_.reset();
    trajectory_.reset();
    strings_.reset();
    state_ = PerformanceState::IDLE;
    publishState();
    return;
  }
  loaded_stamp_ = stamp;
  if (reload) return;  // playback goes on
  ROS_INFO("marionette_controller: loaded a %.3f s performance of %zu joints and %zu strings", performance_->duration(),
           performance_->jointNames().size(), performance_->stringNames().size());
  if (autostart_) {
    start();
  } else {
    state_ = PerformanceState::STOPPED;
    time_ = 0.0;
    publishState();
  }
}

void MarionetteController::start() {
  started_ = ros::Time::now();
  time_ = 0.0;
  state_ = PerformanceState::PLAYING;
  publishState();
}

bool MarionetteController::onStart(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  if (!performance_) {
    res.success = false;
    res.message = "no performance loaded yet (waiting for admissible_trajectory and string_setpoints)";
    return true;
  }
  start();
  res.success = true;
  res.message = "playing from the beginning";
  return true;
}

bool MarionetteController::onStop(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res) {
  if (!performance_) {
    res.success = false;
    res.message = "no performance loaded";
    return true;
  }
  state_ = PerformanceState::STOPPED;
  publishState();
  res.success = true;
  res.message = "stopped at " + std::to_string(time_) + " s";
  return true;
}

void MarionetteController::publishState() {
  PerformanceState msg;
  msg.header.stamp = ros::Time::now();
  msg.state = state_;
  msg.time = time_;
  msg.duration = performance_ ? performance_->duration() : 0.0;
  msg.completed = completed_;
  state_pub_.publish(msg);
  last_state_publish_ = msg.header.stamp;
}

void MarionetteController::onTimer(const ros::TimerEvent&) {
  const ros::Time now = ros::Time::now();
  if (!performance_) {
    if ((now - last_state_publish_).toSec() >= 0.1) publishState();
    return;
  }
  if (state_ == PerformanceState::PLAYING) {
    time_ = (now - started_).toSec();
    const double duration = performance_->duration();
    if (time_ >= duration) {
      if (loop_) {
        const double laps = std::floor(time_ / duration);
        started_ += ros::Duration(laps * duration);
        time_ -= laps * duration;
        completed_ += static_cast<uint32_t>(laps);
      } else {
        time_ = duration;
        state_ = PerformanceState::FINISHED;
        ++completed_;
        publishSample(now, time_);
        publishState();
        return;
      }
    }
  }
  publishSample(now, time_);
  if ((now - last_state_publish_).toSec() >= 0.1) publishState();
}

void MarionetteController::publishSample(const ros::Time& now, double t) {
  const Performance& p = *performance_;
  joints_msg_.header.stamp = now;
  p.sampleJoints(t, joints_msg_);
  joint_pub_.publish(joints_msg_);

  StringSetpoints setpoints;
  setpoints.header.stamp = now;
  setpoints.header.frame_id = p.frameId();
  p.sampleStrings(t, setpoints.strings);
  setpoint_pub_.publish(setpoints);

  std::vector<geometry_msgs::TransformStamped> transforms;
  for (const StringState& s : setpoints.strings) {
    geometry_msgs::TransformStamped tf;
    tf.header = setpoints.header;
    tf.child_frame_id = s.name + "_control_point";
    tf.transform.translation.x = s.control_point.x;
    tf.transform.translation.y = s.control_point.y;
    tf.transform.translation.z = s.control_point.z;
    tf.transform.rotation.w = 1.0;
    transforms.push_back(tf);
  }
  if (!transforms.empty()) tf_broadcaster_.sendTransform(transforms);

  visualization_msgs::MarkerArray markers;
  auto lines = marker(p.frameId(), now, "strings", visualization_msgs::Marker::LINE_LIST, 0.004, color(0.1f, 0.8f, 0.2f));
  auto tops = marker(p.frameId(), now, "control_points", visualization_msgs::Marker::SPHERE_LIST, 0.02,
                     color(0.2f, 0.4f, 1.0f));
  for (const StringState& s : setpoints.strings) {
    const std_msgs::ColorRGBA c = createTensionMarginColor(s.tension_margin, s.min_tension);
    lines.points.push_back(s.control_point);
    lines.points.push_back(s.hook);
    lines.colors.push_back(c);
    lines.colors.push_back(c);
    tops.points.push_back(s.control_point);
  }
  markers.markers.push_back(lines);
  markers.markers.push_back(tops);
  if (show_source_ && p.hasSkeleton()) {
    std::vector<geometry_msgs::Point> points;
    p.sampleSkeleton(t, points);
    for (geometry_msgs::Point& q : points) {
      q.x += source_offset_[0];
      q.y += source_offset_[1];
      q.z += source_offset_[2];
    }
    auto bones = marker(p.frameId(), now, "source", visualization_msgs::Marker::LINE_LIST, 0.012,
                        color(0.95f, 0.6f, 0.1f));
    for (const auto& [from, to] : p.skeletonSegments()) {
      bones.points.push_back(points[from]);
      bones.points.push_back(points[to]);
    }
    auto joints = marker(p.frameId(), now, "source_joints", visualization_msgs::Marker::SPHERE_LIST, 0.025,
                         color(0.95f, 0.6f, 0.1f));
    joints.points = points;
    markers.markers.push_back(bones);
    markers.markers.push_back(joints);
  }
  marker_pub_.publish(markers);
}

}  // namespace marionette_morph
