// marionette_controller: streams a performance (see marionette_morph/ros/marionette_controller.hpp).
#include <ros/ros.h>

#include "marionette_morph/ros/marionette_controller.hpp"

int main(int argc, char** argv) {
  ros::init(argc, argv, "marionette_controller");
  try {
    marionette_morph::MarionetteController controller(ros::NodeHandle(), ros::NodeHandle("~"));
    ros::spin();
  } catch (const std::exception& e) {
    ROS_FATAL("marionette_controller: %s", e.what());
    return 1;
  }
  return 0;
}
