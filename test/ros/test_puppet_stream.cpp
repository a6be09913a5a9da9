// rostest (test/puppet_stream.test): morph.launch model:=puppet: a motion-capture goal
// (a short window of the CMU recording, mapped by the puppet's bvh_map) is morphed by
// the server and streamed by the controller: joint_states of all 40 variables, tf of
// the bodies (from urdf/puppet.urdf) and of the six control points, six strings and the
// actor's own skeleton drawn.
#include <actionlib/client/simple_action_client.h>
#include <gtest/gtest.h>
#include <tf2_ros/transform_listener.h>
#include <visualization_msgs/MarkerArray.h>

#include <cmath>
#include <limits>
#include <mutex>

#include "marionette_morph/StringSetpoints.h"
#include "ros_test_helpers.hpp"

using namespace marionette_morph;
using namespace marionette_morph::rostest_helpers;

namespace {
tf2_ros::Buffer* tf_buffer = nullptr;
}

TEST(PuppetStream, MotionCaptureGoalIsMorphedAndStreamed) {
  actionlib::SimpleActionClient<marionette_morph::MorphAction> client("/morph_server/morph", true);
  ASSERT_TRUE(client.waitForServer(ros::Duration(30.0)));
  const std::string dir = MARIONETTE_MORPH_SOURCE_DIR;
  MorphGoal goal;
  goal.model = "puppet";
  const SourceRecording recording = readSource(dir + "/data/mocap/cmu-01_01.bvh", defaultConfigPath("puppet"), {1.0, 0.25});
  goal.source = createSourceTrajectoryMsg(recording.motion);
  goal.tolerance = 1e-3;  // a loose stop: this test is about the pipeline, not the optimum
  // The actor's own skeleton, drawn beside the puppet.
  const Skeleton& actor = recording.skeleton;
  goal.source_skeleton = createSkeletonTrajectoryMsg(actor, ros::Time(), "");
  client.sendGoal(goal);
  ASSERT_TRUE(waitFor([&] { return client.getState().isDone(); }, 240.0));
  ASSERT_EQ(client.getState(), actionlib::SimpleClientGoalState::SUCCEEDED) << client.getState().getText();
  const MorphResultConstPtr result = client.getResult();
  EXPECT_EQ(result->trajectory.joint_names.size(), 40u);
  EXPECT_LT(result->max_loop_residual, 1e-9);

  ros::NodeHandle nh;
  std::mutex mutex;
  sensor_msgs::JointState joints;
  visualization_msgs::MarkerArray markers;
  auto s1 = nh.subscribe<sensor_msgs::JointState>("/joint_states", 10, [&](const sensor_msgs::JointStateConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex);
    joints = *m;
  });
  auto s2 = nh.subscribe<visualization_msgs::MarkerArray>("/marionette_controller/markers", 10,
                                                          [&](const visualization_msgs::MarkerArrayConstPtr& m) {
                                                            std::lock_guard<std::mutex> lock(mutex);
                                                            markers = *m;
                                                          });
  // Every streamed string setpoint: its tension at least its min_tension, the margin
  // said with it (the result's own tensions too).
  int setpoints = 0;
  double least_margin = std::numeric_limits<double>::infinity(), worst_margin_error = 0.0;
  auto s3 = nh.subscribe<StringSetpoints>("/marionette_controller/string_setpoints", 100,
                                          [&](const StringSetpointsConstPtr& m) {
                                            std::lock_guard<std::mutex> lock(mutex);
                                            ++setpoints;
                                            for (const StringState& st : m->strings) {
                                              least_margin = std::min(least_margin, st.tension_margin);
                                              worst_margin_error = std::max(
                                                  worst_margin_error, std::abs(st.tension - st.min_tension - st.tension_margin));
                                            }
                                          });
  for (const auto& point : result->strings.points)
    for (const StringState& st : point.strings) {
      EXPECT_NEAR(st.min_tension, 0.1, 1e-12) << st.name;
      EXPECT_GE(st.tension, st.min_tension) << st.name;
    }
  ASSERT_TRUE(waitFor([&] {
    std::lock_guard<std::mutex> lock(mutex);
    return joints.name.size() == 40 && !markers.markers.empty() && setpoints >= 5;
  }, 20.0)) << "the controller does not stream the puppet";
  {
    std::lock_guard<std::mutex> lock(mutex);
    EXPECT_GE(least_margin, 0.0) << "a streamed tension is below its min_tension";
    EXPECT_LT(worst_margin_error, 1e-9);
  }
  {
    std::lock_guard<std::mutex> lock(mutex);
    EXPECT_EQ(joints.name, result->trajectory.joint_names);
    ASSERT_EQ(markers.markers[0].ns, "strings");
    EXPECT_EQ(markers.markers[0].points.size(), 12u);  // six strings, two ends each
    size_t actor_points = 0;
    for (const auto& m : markers.markers)
      if (m.ns == "source_joints") actor_points = m.points.size();
    EXPECT_EQ(actor_points, actor.point_names.size()) << "the actor's skeleton is not drawn beside the puppet";
  }
  for (const char* frame : {"pelvis", "head", "left_radius", "right_tibia", "left_arm_string_control_point",
                            "right_leg_string_control_point"})
    EXPECT_TRUE(tf_buffer->canTransform("world", frame, ros::Time(0), ros::Duration(10.0))) << frame;
  // The strings' control points are in the plane z = 2 m.
  const auto cp = tf_buffer->lookupTransform("world", "upper_torso_string_control_point", ros::Time(0));
  EXPECT_NEAR(cp.transform.translation.z, 2.0, 1e-12);
}

int main(int argc, char** argv) { return runRosTests(argc, argv, "test_puppet_stream", &tf_buffer); }
