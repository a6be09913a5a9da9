// rostest (test/bag_playback.test): `rosbag record` of a real server's output topics,
// then, with the server gone, `rosbag play` of that bag drives marionette_controller.
#include <actionlib/client/simple_action_client.h>
#include <gtest/gtest.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>

#include <cstdio>
#include <mutex>

#include "marionette_morph/PerformanceState.h"
#include "ros_test_helpers.hpp"

using namespace marionette_morph;
using namespace marionette_morph::rostest_helpers;

namespace {
const std::vector<std::string> kTopics = {"/morph_server/admissible_trajectory", "/morph_server/string_setpoints",
                                          "/morph_server/source_skeleton"};

bool nodeAlive(const std::string& name) {
  std::vector<std::string> nodes;
  ros::master::getNodes(nodes);
  return std::find(nodes.begin(), nodes.end(), name) != nodes.end();
}

bool fileExists(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f) std::fclose(f);
  return f != nullptr;
}
}  // namespace

TEST(BagPlayback, RecordedServerOutputDrivesTheControllerWithNoServerRunning) {
  const std::string bag_path = std::string(std::getenv("ROS_HOME") ? std::getenv("ROS_HOME") : "/tmp") +
                               "/marionette_morph_recorded_" + std::to_string(::getpid()) + ".bag";
  std::remove(bag_path.c_str());

  // 1. A real server and rosbag record of its output topics.
  ChildProcess server({MORPH_SERVER_EXECUTABLE});
  // --limit 1: it closes the bag and exits by itself once each topic has one message.
  std::vector<std::string> record = {"/usr/bin/rosbag", "record", "--quiet", "--limit=1", "-O", bag_path};
  record.insert(record.end(), kTopics.begin(), kTopics.end());
  ChildProcess recorder(record);
  ASSERT_TRUE(server.running() && recorder.running());
  actionlib::SimpleActionClient<marionette_morph::MorphAction> client("/morph_server/morph", true);
  ASSERT_TRUE(client.waitForServer(ros::Duration(30.0)));
  for (const std::string& topic : kTopics)
    ASSERT_TRUE(waitFor([&] { return !subscribersOf(topic).empty(); }, 30.0)) << "rosbag record never subscribed to " << topic;
  client.sendGoal(wavingGoal(2.0));
  ASSERT_TRUE(waitFor([&] { return client.getState().isDone(); }, 120.0));
  ASSERT_EQ(client.getState(), actionlib::SimpleClientGoalState::SUCCEEDED) << client.getState().getText();
  const MorphResultConstPtr result = client.getResult();

  // 2. The recorder ends; stop the server. The bag holds one message per topic,
  // stamped like the result.
  int record_status = -1;
  ASSERT_TRUE(recorder.waitExit(30.0, &record_status)) << "rosbag record did not get a message on every topic";
  EXPECT_EQ(record_status, 0) << "rosbag record did not exit cleanly";
  server.stop();
  ASSERT_TRUE(waitFor([] { return !nodeAlive("/morph_server"); }, 10.0)) << "the server is still registered";
  ASSERT_TRUE(fileExists(bag_path)) << bag_path;
  {
    rosbag::Bag bag(bag_path, rosbag::bagmode::Read);
    rosbag::View view(bag);
    EXPECT_EQ(view.size(), 3u);
    for (const rosbag::MessageInstance& m : view)
      if (auto t = m.instantiate<trajectory_msgs::JointTrajectory>()) {
        EXPECT_EQ(t->header.stamp, result->trajectory.header.stamp);
      }
  }

  // 3. A controller configured as in morph.launch, and rosbag play.
  ros::NodeHandle nh;
  std::mutex mutex;
  sensor_msgs::JointState last;
  int count = 0;
  PerformanceState state;
  auto joints_sub = nh.subscribe<sensor_msgs::JointState>("/joint_states", 100, [&](const sensor_msgs::JointStateConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex);
    last = *m;
    ++count;
  });
  auto state_sub = nh.subscribe<PerformanceState>("/playback_controller/state", 10, [&](const PerformanceStateConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex);
    state = *m;
  });
  ChildProcess controller({MARIONETTE_CONTROLLER_EXECUTABLE, "__name:=playback_controller",
                           "admissible_trajectory:=/morph_server/admissible_trajectory",
                           "string_setpoints:=/morph_server/string_setpoints",
                           "source_skeleton:=/morph_server/source_skeleton"});
  ASSERT_TRUE(waitFor([&] { std::lock_guard<std::mutex> l(mutex); return state.state == PerformanceState::IDLE; }, 30.0))
      << "the controller did not come up";
  EXPECT_EQ(count, 0) << "joint_states before any performance";
  // --keep-alive (the README says so too), so the latched messages wait for a controller that
  // connects after rosbag play has published them (without it, a controller slower than
  // play's 0.2 s advertise delay misses a three-message bag).
  ChildProcess player({"/usr/bin/rosbag", "play", "--quiet", "--keep-alive", bag_path});
  ASSERT_TRUE(waitFor([&] { std::lock_guard<std::mutex> l(mutex); return state.state == PerformanceState::PLAYING; }, 30.0))
      << "the played bag did not start a performance";
  EXPECT_FALSE(nodeAlive("/morph_server"));
  ASSERT_TRUE(waitFor([&] { std::lock_guard<std::mutex> l(mutex); return state.state == PerformanceState::FINISHED; }, 30.0))
      << "the performance did not finish";
  std::lock_guard<std::mutex> lock(mutex);
  EXPECT_NEAR(state.duration, 2.0, 1e-9);
  EXPECT_GT(count, 100);  // 2 s at 100 Hz, and holding
  ASSERT_EQ(last.name, result->trajectory.joint_names);
  for (size_t j = 0; j < last.name.size(); ++j)  // holds the last sample
    EXPECT_NEAR(last.position[j], result->trajectory.points.back().positions[j], 1e-12) << last.name[j];
  std::remove(bag_path.c_str());
}

int main(int argc, char** argv) { return runRosTests(argc, argv, "test_bag_playback"); }
