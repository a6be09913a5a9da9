// marionette_controller: streams a performance (see marionette_morph/ros/marionette_controller.hpp).
#include <ros/ros.h>

#include "marionette_morph/ros/marionette_controller.hpp"
#include "marionette_morph/ros/master_reconnect.hpp"

int main(int argc, char** argv) {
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
