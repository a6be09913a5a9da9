<?xml version="1.0"?>
<package format="2">
  <name>marionette_morph</name>
  <version>0.1.0</version>
  <description>
    Trajectory morphing for string marionettes: maps a source motion (key frames,
    motion capture) onto a marionette and finds the closest dynamically admissible
    trajectory and its string inputs with a projection-operator Newton method (PRONTO).
  </description>
  <maintainer email="maintainers@marionette-morph.invalid">marionette_morph maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>
  <build_depend>eigen</build_depend>
  <build_depend>yaml-cpp</build_depend>
  <build_depend>sundials</build_depend>
  <build_depend>message_generation</build_depend>
  <depend>roscpp</depend>
  <depend>actionlib</depend>
  <depend>actionlib_msgs</depend>
  <depend>std_msgs</depend>
  <depend>std_srvs</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>trajectory_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>tf2_ros</depend>
  <depend>rosbag</depend>
  <exec_depend>message_runtime</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>rviz</exec_depend>
  <test_depend>rostest</test_depend>
  <test_depend>rosunit</test_depend>
</package>
