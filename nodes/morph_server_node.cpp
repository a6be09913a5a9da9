// morph_server: the morph action server (see marionette_morph/ros/morph_server.hpp).
#include <ros/ros.h>

#include "marionette_morph/core/allocator.hpp"
#include "marionette_morph/ros/master_reconnect.hpp"
#include "marionette_morph/ros/morph_server.hpp"

int main(int argc, char** argv) {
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
