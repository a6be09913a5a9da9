// morph_server: the morph action server (see marionette_morph/ros/morph_server.hpp).
#include <ros/ros.h>

#include <cstdio>

#include "marionette_morph/core/allocator.hpp"
#include "marionette_morph/io/usage.hpp"
#include "marionette_morph/ros/master_reconnect.hpp"
#include "marionette_morph/ros/morph_server.hpp"

namespace {
const char* kUsage =
    "usage: morph_server [_param:=value ...]   (a ROS node: needs a roscore)\n"
    "Serves the action ~morph (marionette_morph/Morph) for the models under ~models/<name>\n"
    "(each a morph config, as config/<name>.yaml; morph.launch loads one) and publishes the\n"
    "latched ~admissible_trajectory, ~string_setpoints and ~source_skeleton of each converged morph.\n"
    "parameters: ~goal_policy (queue | preempt), ~max_queued_goals (16), ~workers (1),\n"
    "  ~max_wall_time (600 s; 0: none), ~max_horizon (120 s), ~max_source_points (100000),\n"
    "  ~frame_id (model_world), ~strict_joints (true)\n"
    "examples:\n"
    "  roslaunch marionette_morph morph.launch model:=puppet\n"
    "  rosrun marionette_morph morph_server _goal_policy:=preempt _workers:=2   (with ~models set)\n";
}  // namespace

int main(int argc, char** argv) {
  if (marionette_morph::helpRequested(argc, argv)) {
    std::fputs(kUsage, stdout);
    return 0;
  }
  marionette_morph::keepFreedMemoryForReuse();
  ros::init(argc, argv, "morph_server");
  try {
    marionette_morph::MorphServer server(ros::NodeHandle("~"));
    marionette_morph::MasterReconnect reconnect(ros::NodeHandle(), {});  // across a roscore restart
    ros::spin();
  } catch (const std::exception& e) {
    ROS_FATAL("morph_server: %s", e.what());
    return 1;
  }
  return 0;
}
