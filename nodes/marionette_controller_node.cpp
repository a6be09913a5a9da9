// marionette_controller: streams a performance (see marionette_morph/ros/marionette_controller.hpp).
#include <ros/ros.h>

#include <cstdio>

#include "marionette_morph/io/usage.hpp"
#include "marionette_morph/ros/marionette_controller.hpp"
#include "marionette_morph/ros/master_reconnect.hpp"

namespace {
const char* kUsage =
    "usage: marionette_controller [_param:=value ...] [topic:=remapped ...]   (a ROS node: needs a roscore)\n"
    "Plays the performance it receives on admissible_trajectory, string_setpoints and source_skeleton\n"
    "(the server's latched topics, or a bag of them) as joint_states, ~string_setpoints, tf of the\n"
    "control points, ~markers and the latched ~state; services ~start and ~stop.\n"
    "parameters: ~rate (100 Hz), ~loop (false), ~autostart (true), ~show_source (true),\n"
    "  ~source_offset ([-0.5, 0, 0] m)\n"
    "examples:\n"
    "  roslaunch marionette_morph morph.launch loop:=true   (with the server and robot_state_publisher)\n"
    "  rosrun marionette_morph marionette_controller _rate:=50 admissible_trajectory:=/morph_server/admissible_trajectory \\\n"
    "      string_setpoints:=/morph_server/string_setpoints source_skeleton:=/morph_server/source_skeleton\n";
}  // namespace

int main(int argc, char** argv) {
  if (marionette_morph::helpRequested(argc, argv)) {
    std::fputs(kUsage, stdout);
    return 0;
  }
  ros::init(argc, argv, "marionette_controller");
  try {
    const ros::NodeHandle private_nh("~");
    marionette_morph::MarionetteController controller(ros::NodeHandle(), private_nh);
    // Across a roscore restart: its topics and its two services registered again.
    marionette_morph::MasterReconnect reconnect(ros::NodeHandle(),
                                                {private_nh.resolveName("start"), private_nh.resolveName("stop")});
    ros::spin();
  } catch (const std::exception& e) {
    ROS_FATAL("marionette_controller: %s", e.what());
    return 1;
  }
  return 0;
}
