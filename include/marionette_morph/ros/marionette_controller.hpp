// marionette_controller: streams a performance (an admissible trajectory and its
// string setpoints) at a fixed rate, interpolating between the samples.
//
// Subscribes (relative names; remap to /morph_server/... or play them from a bag):
//   admissible_trajectory  trajectory_msgs/JointTrajectory
//   string_setpoints       marionette_morph/StringTrajectory (same header.stamp)
//   source_skeleton        marionette_morph/SkeletonTrajectory (optional, same stamp)
// Publishes:
//   joint_states           sensor_msgs/JointState, every configuration variable
//                          (robot_state_publisher makes the bodies' tf from the URDF)
//   ~string_setpoints      marionette_morph/StringSetpoints: per string its control
//                          point and length with their rates, accelerations, tension
//   ~markers               visualization_msgs/MarkerArray: strings (red where one would
//                          have to push), control points, and the source skeleton
//   ~state                 marionette_morph/PerformanceState (latched)
//   tf                     <string>_control_point in the performance's frame
// Services (std_srvs/Trigger): ~start (from the beginning), ~stop (hold where it is).
// Parameters: ~rate (Hz, 100), ~loop (false: hold the last sample at the end),
//   ~autostart (true: play each new performance at once), ~show_source (true),
//   ~source_offset ([x, y, z] m, where the source skeleton is drawn relative to the
//   marionette, default [-0.5, 0, 0]).
#pragma once

#include <ros/ros.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/transform_broadcaster.h>

#include <memory>
#include <optional>

#include "marionette_morph/PerformanceState.h"
#include "marionette_morph/ros/performance.hpp"

namespace marionette_morph {

class MarionetteController {
 public:
  MarionetteController(ros::NodeHandle nh, ros::NodeHandle private_nh);

 private:
  void onTrajectory(const trajectory_msgs::JointTrajectory::ConstPtr& msg);
  void onStrings(const StringTrajectory::ConstPtr& msg);
  void onSkeleton(const SkeletonTrajectory::ConstPtr& msg);
  /// Builds a performance once a trajectory and strings with the same stamp are in.
  void tryLoad();
  void onTimer(const ros::TimerEvent& event);
  bool onStart(std_srvs::Trigger::Request& req, std_srvs::Trigger::Response& res);
  bool onStop(std_srvs::Trigger::Request& req, std_srvs::Trigger::Response& res);
  void start();
  void publishState();
  void publishSample(const ros::Time& now, double t);

  ros::NodeHandle nh_, private_nh_;
  double rate_ = 100.0;
  bool loop_ = false, autostart_ = true, show_source_ = true;
  std::vector<double> source_offset_{-0.5, 0.0, 0.0};
  ros::Subscriber trajectory_sub_, strings_sub_, skeleton_sub_;
  ros::Publisher joint_pub_, setpoint_pub_, marker_pub_, state_pub_;
  ros::ServiceServer start_srv_, stop_srv_;
  ros::Timer timer_;
  tf2_ros::TransformBroadcaster tf_broadcaster_;

  trajectory_msgs::JointTrajectory::ConstPtr trajectory_;
  StringTrajectory::ConstPtr strings_;
  SkeletonTrajectory::ConstPtr skeleton_;
  std::optional<Performance> performance_;
  ros::Time loaded_stamp_;  // header stamp of the loaded performance's messages
  std::string state_ = PerformanceState::IDLE;
  ros::Time started_;       // when the performance time was 0
  double time_ = 0.0;       // current performance time (s)
  uint32_t completed_ = 0;
  ros::Time last_state_publish_;
  // Reused message buffers.
  sensor_msgs::JointState joints_msg_;
};

}  // namespace marionette_morph
