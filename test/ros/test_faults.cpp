// Faults the ROS pipeline must survive, with real processes on a real roscore that
// this test starts itself (on a port of its own, so that it can kill and restart it):
// a controller killed with SIGKILL during a performance, the master restarted under a
// running server and controller, the server killed during a solve.
#include <actionlib/client/simple_action_client.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>

#include "marionette_morph/PerformanceState.h"
#include "ros_test_helpers.hpp"

using namespace marionette_morph;
using namespace marionette_morph::rostest_helpers;
using Client = actionlib::SimpleActionClient<marionette_morph::MorphAction>;

namespace {
std::string master_port;
std::unique_ptr<ChildProcess> roscore;

std::string scratch(const std::string& name) {
  return std::string(std::getenv("ROS_HOME") ? std::getenv("ROS_HOME") : "/tmp") + "/faults_" +
         std::to_string(::getpid()) + "_" + name;
}

std::string readAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void startRoscore() {
  roscore = std::make_unique<ChildProcess>(std::vector<std::string>{"/usr/bin/roscore", "-p", master_port}, true);
  ASSERT_TRUE(roscore->running());
  ASSERT_TRUE(waitFor([] { return ros::master::check(); }, 60.0)) << "roscore did not come up on port " << master_port;
}

ChildProcess server() { return ChildProcess({MORPH_SERVER_EXECUTABLE, "__name:=morph_server"}); }

ChildProcess controller() {
  return ChildProcess({MARIONETTE_CONTROLLER_EXECUTABLE, "__name:=marionette_controller", "_rate:=50",
                       "admissible_trajectory:=/morph_server/admissible_trajectory",
                       "string_setpoints:=/morph_server/string_setpoints", "source_skeleton:=/morph_server/source_skeleton"});
}

/// morph_client in a shell, its stderr kept in a file.
std::unique_ptr<ChildProcess> client(const std::string& args, const std::string& stderr_path) {
  return std::make_unique<ChildProcess>(std::vector<std::string>{
      "/bin/sh", "-c", "exec " + std::string(MORPH_CLIENT_EXECUTABLE) + " " + args + " 2> " + stderr_path});
}

int exitCode(int status) { return WIFEXITED(status) ? WEXITSTATUS(status) : -1; }

/// The controller's latched state, and when it last came.
struct StateLog {
  std::mutex mutex;
  PerformanceState last;
  ros::WallTime received;
  ros::Subscriber sub;
  StateLog() {
    sub = ros::NodeHandle().subscribe<PerformanceState>("/marionette_controller/state", 10,
                                                        [this](const PerformanceState::ConstPtr& s) {
                                                          std::lock_guard<std::mutex> lock(mutex);
                                                          last = *s;
                                                          received = ros::WallTime::now();
                                                        });
  }
  /// Playing a performance of `duration`, at `before` s into it or earlier.
  bool playing(double duration, double before = 1e9) {
    std::lock_guard<std::mutex> lock(mutex);
    return last.state == PerformanceState::PLAYING && std::abs(last.duration - duration) < 1e-6 && last.time < before;
  }
  double time() {
    std::lock_guard<std::mutex> lock(mutex);
    return last.time;
  }
};
}  // namespace

TEST(Faults, AControllerKilledDuringAPerformanceTakesItUpWhenStartedAgain) {
  ChildProcess morph_server = server();
  auto first = std::make_unique<ChildProcess>(controller());
  StateLog state;
  Client action("/morph_server/morph", true);
  ASSERT_TRUE(action.waitForServer(ros::Duration(30.0)));
  action.sendGoal(wavingGoal());  // a 10 s performance
  ASSERT_TRUE(waitFor([&] { return action.getState().isDone(); }, 60.0));
  ASSERT_EQ(action.getState(), actionlib::SimpleClientGoalState::SUCCEEDED) << action.getState().getText();
  // Killed 2 s into the 10 s performance.
  ASSERT_TRUE(waitFor([&] { return state.playing(10.0) && state.time() > 2.0; }, 30.0)) << "the performance did not start";
  first->killHard();
  const double killed_at = state.time();
  ChildProcess second = controller();
  // The new controller receives the latched performance and plays it from the start: a
  // time before the one it was killed at (the killed one's last messages cannot go back).
  ASSERT_TRUE(waitFor([&] { return state.playing(10.0, killed_at); }, 30.0))
      << "the restarted controller did not take up the performance";
  EXPECT_LT(state.time(), 5.0);
}

TEST(Faults, AServerKilledDuringASolveIsReportedByTheClientAndARestartedServerServes) {
  // An 80 s source: its morph takes about 2 s, time to kill the server in the middle.
  const std::string source = scratch("long.csv"), errors = scratch("client.err");
  {
    const SourceMotion motion =
        repeatedMotion(readSourceCsv(std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/waving-arm.csv"), 8);
    std::ofstream csv(source);
    csv << "time," << motion.joints[0] << "," << motion.joints[1] << "\n";
    for (size_t k = 0; k < motion.times.size(); ++k)
      csv << motion.times[k] << "," << motion.positions(k, 0) << "," << motion.positions(k, 1) << "\n";
  }
  auto morph_server = std::make_unique<ChildProcess>(server());
  auto waiting = client("--source " + source + " --timeout 120", errors);
  ASSERT_TRUE(waitFor([&] { return readAll(errors).find("iter ") != std::string::npos; }, 60.0))
      << "the solve did not start: " << readAll(errors);
  morph_server->killHard();
  const ros::WallTime killed = ros::WallTime::now();
  int status = -1;
  ASSERT_TRUE(waiting->waitExit(15.0, &status)) << "the client hangs with its server gone: " << readAll(errors);
  const double noticed = (ros::WallTime::now() - killed).toSec();
  std::printf("the client noticed its server gone after %.2f s\n", noticed);
  EXPECT_EQ(exitCode(status), 1) << readAll(errors);
  EXPECT_NE(readAll(errors).find("went away"), std::string::npos) << readAll(errors);

  morph_server = std::make_unique<ChildProcess>(server());
  auto next = client("--source " + std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/waving-arm.csv --duration 1 --timeout 120",
                     errors);
  ASSERT_TRUE(next->waitExit(120.0, &status));
  EXPECT_EQ(exitCode(status), 0) << readAll(errors);
}

TEST(Faults, AfterARoscoreRestartTheServerAndTheControllerServeTheNextGoal) {
  ChildProcess morph_server = server();
  ChildProcess marionette_controller = controller();
  ASSERT_TRUE(waitFor([] { return ros::service::exists("/marionette_controller/start", false) &&
                                  !subscribersOf("/morph_server/morph/goal").empty(); },
                      30.0));
  roscore->stop();
  ASSERT_FALSE(ros::master::check());
  startRoscore();
  // The new master learns of both nodes again: the server's goal subscription, the
  // controller's services.
  ASSERT_TRUE(waitFor([] { return ros::service::exists("/marionette_controller/start", false) &&
                                  !subscribersOf("/morph_server/morph/goal").empty(); },
                      30.0))
      << "the nodes did not register again with the new master";
  // A client started now finds the server, and the controller plays the result.
  const std::string errors = scratch("restart.err");
  auto next = client("--source " + std::string(MARIONETTE_MORPH_SOURCE_DIR) +
                         "/data/waving-arm.csv --duration 2 --wait-performance --timeout 120",
                     errors);
  int status = -1;
  ASSERT_TRUE(next->waitExit(120.0, &status)) << readAll(errors);
  EXPECT_EQ(exitCode(status), 0) << readAll(errors);
  EXPECT_NE(readAll(errors).find("SUCCEEDED"), std::string::npos) << readAll(errors);
}

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  master_port = std::to_string(21000 + ::getpid() % 20000);
  const std::string uri = "http://127.0.0.1:" + master_port;
  ::setenv("ROS_MASTER_URI", uri.c_str(), 1);  // for this process and the nodes it starts
  ros::init(argc, argv, "test_faults", ros::init_options::NoSigintHandler);
  startRoscore();
  if (::testing::Test::HasFatalFailure()) return 1;
  ros::AsyncSpinner spinner(2);
  spinner.start();
  const int status = RUN_ALL_TESTS();
  roscore->stop();  // while ROS is up: ChildProcess waits with ros::ok()
  ros::shutdown();
  return status;
}
