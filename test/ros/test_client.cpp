// rostest (test/client.test): morph_client against a real server, with a source from
// a rosbag of sensor_msgs/JointState messages, and with bad input.
#include <gtest/gtest.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>

#include <cstdio>
#include <fstream>
#include <set>

#include "ros_test_helpers.hpp"

using namespace marionette_morph;
using namespace marionette_morph::rostest_helpers;

namespace {
std::string scratch(const std::string& name) {
  return std::string(std::getenv("ROS_HOME") ? std::getenv("ROS_HOME") : "/tmp") + "/client_test_" +
         std::to_string(::getpid()) + "_" + name;
}

int runClient(const std::vector<std::string>& args, double timeout = 240.0) {
  std::vector<std::string> argv = {MORPH_CLIENT_EXECUTABLE, "--quiet"};
  argv.insert(argv.end(), args.begin(), args.end());
  ChildProcess client(argv);
  int status = -1;
  if (!client.waitExit(timeout, &status)) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

bool exists(const std::string& path) { return std::ifstream(path).good(); }
}  // namespace

TEST(MorphClient, JointStateBagBecomesAGoalAndTheResultIsWritten) {
  // The first 2 s of the waving motion as JointState messages at 100 Hz, stamped.
  const MorphGoal goal = wavingGoal(2.0);
  const std::string source = scratch("source.bag"), out = scratch("result.csv"), result_bag = scratch("result.bag"),
                    report = scratch("report.json");
  {
    rosbag::Bag bag(source, rosbag::bagmode::Write);
    for (const auto& p : goal.source.points) {
      sensor_msgs::JointState js;
      js.header.stamp = ros::Time(1000.0) + p.time_from_start;
      js.name = {"elbow", "shoulder"};  // another order than the map's
      js.position = {p.positions[1], p.positions[0]};
      bag.write("/actor/joint_states", js.header.stamp, js);
    }
  }
  ASSERT_EQ(runClient({"--source", source, "--out", out, "--bag", result_bag, "--report", report}), 0);
  // result.csv: the CLI's layout, 201 samples.
  std::ifstream csv(out);
  std::string header, line;
  std::getline(csv, header);
  EXPECT_EQ(header.rfind("time,shoulder,elbow,string_x,string_length,shoulder_dot", 0), 0u) << header;
  EXPECT_NE(header.find("string_tension"), std::string::npos) << header;
  int rows = 0;
  while (std::getline(csv, line)) rows += !line.empty();
  EXPECT_EQ(rows, 201);
  // The result bag: the server's three topics.
  rosbag::Bag bag(result_bag, rosbag::bagmode::Read);
  rosbag::View view(bag);
  std::set<std::string> topics;
  for (const rosbag::MessageInstance& m : view) {
    topics.insert(m.getTopic());
    // Latched, as on the server: `rosbag play --keep-alive` serves late subscribers.
    const boost::shared_ptr<const ros::M_string> connection = m.getConnectionHeader();
    ASSERT_TRUE(connection && connection->count("latching")) << m.getTopic();
    EXPECT_EQ(connection->at("latching"), "1") << m.getTopic();
  }
  EXPECT_EQ(topics, (std::set<std::string>{"/morph_server/admissible_trajectory", "/morph_server/string_setpoints",
                                           "/morph_server/source_skeleton"}));
  std::ifstream json(report);
  const std::string text((std::istreambuf_iterator<char>(json)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("\"converged\": true"), std::string::npos) << text;
  EXPECT_NE(text.find("\"model\": \"paper_arm\""), std::string::npos) << text;  // the plots' titles name it
  for (const std::string& f : {source, out, result_bag, report}) std::remove(f.c_str());
}

TEST(MorphClient, BadSourcesAndRejectedGoalsExitWithTwoAndWriteNothing) {
  const std::string out = scratch("bad.csv");
  EXPECT_EQ(runClient({"--source", scratch("missing.csv"), "--out", out}), 2);
  EXPECT_EQ(runClient({"--source", std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/waving-arm.csv", "--model",
                       "puppet_x", "--out", out}),
            2);  // rejected by the server: unknown model
  EXPECT_FALSE(exists(out));
  const std::string empty_bag = scratch("empty.bag");
  { rosbag::Bag bag(empty_bag, rosbag::bagmode::Write); }
  EXPECT_EQ(runClient({"--source", empty_bag, "--out", out}), 2);
  EXPECT_FALSE(exists(out));
  std::remove(empty_bag.c_str());
}

int main(int argc, char** argv) { return runRosTests(argc, argv, "test_client"); }
