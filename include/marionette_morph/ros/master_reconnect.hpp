// Keeps a node findable across a restart of the ROS master.
//
// A ROS 1 node registers its publishers, subscribers and services with the master once,
// when it makes them. The connections between nodes are peer to peer and outlive the
// master, but a master started again knows none of the node's topics: a client started
// afterwards cannot find the morph server, nor a new rviz the controller's markers.
// MasterReconnect polls the master (a timer every `period`) and, when it answers as
// another master than before (its /run_id changed, or it came back after being away),
// registers again every topic this process publishes or subscribes to and the services
// named to it. The master then tells the other nodes, and new ones find this one.
#pragma once

#include <ros/ros.h>

#include <string>
#include <vector>

namespace marionette_morph {

class MasterReconnect {
 public:
  /// `services`: the names (resolved) of this node's services (roscpp offers no list).
  MasterReconnect(ros::NodeHandle nh, std::vector<std::string> services, double period = 1.0);

  /// How many times the node registered again (for tests and logs).
  int reconnections() const { return reconnections_; }

 private:
  void check(const ros::WallTimerEvent&);
  /// Registers every topic and service again; false if the master refused one.
  bool registerAgain();

  ros::NodeHandle nh_;
  std::vector<std::string> services_;
  ros::WallTimer timer_;
  std::string run_id_;   // of the master last seen
  bool away_ = false;    // the last check found no master
  int reconnections_ = 0;
};

}  // namespace marionette_morph
