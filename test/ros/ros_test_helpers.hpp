// Shared pieces of the rostests: goals from the package's waving motion, waiting on a
// predicate with a timeout (never a fixed sleep), and child processes.
#pragma once

#include <gtest/gtest.h>
#include <ros/ros.h>
#include <tf2_ros/transform_listener.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <functional>
#include <string>
#include <vector>

#include "marionette_morph/MorphAction.h"
#include "marionette_morph/io/csv.hpp"
#include "marionette_morph/ros/conversions.hpp"

extern char** environ;

namespace marionette_morph {
namespace rostest_helpers {

/// The waving motion of data/waving-arm.csv, up to `until` seconds.
inline MorphGoal wavingGoal(double until = 1e9) {
  SourceMotion motion = readSourceCsv(std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/waving-arm.csv");
  size_t n = 0;
  while (n < motion.times.size() && motion.times[n] <= until + 1e-9) ++n;
  motion.times.resize(n);
  motion.positions.conservativeResize(n, Eigen::NoChange);
  MorphGoal goal;
  goal.model = "paper_arm";
  goal.source = createSourceTrajectoryMsg(motion);
  return goal;
}

/// The waving motion repeated `times` times back to back (it starts and ends at rest):
/// a goal that runs long enough (the 80 s one about 2 s) for others to queue behind it.
inline MorphGoal repeatedWavingGoal(int times) {
  MorphGoal goal;
  goal.model = "paper_arm";
  goal.source = createSourceTrajectoryMsg(
      repeatedMotion(readSourceCsv(std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/waving-arm.csv"), times));
  return goal;
}

/// Polls `done` every 5 ms until it holds or `timeout` (s, wall time) passes.
inline bool waitFor(const std::function<bool()>& done, double timeout) {
  const ros::WallTime deadline = ros::WallTime::now() + ros::WallDuration(timeout);
  while (!done()) {
    if (ros::WallTime::now() > deadline || !ros::ok()) return false;
    ros::WallDuration(0.005).sleep();
  }
  return true;
}

/// A child process (argv[0] is a path), interrupted (SIGINT) and reaped on request.
class ChildProcess {
 public:
  /// With `own_group` the process leads a process group of its own, and the signals
  /// below go to the whole group (roscore: roslaunch and the rosmaster it starts).
  explicit ChildProcess(const std::vector<std::string>& argv, bool own_group = false) : group_(own_group) {
    std::vector<char*> args;
    for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    posix_spawnattr_t attributes;
    posix_spawnattr_init(&attributes);
    if (own_group) {
      posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETPGROUP);
      posix_spawnattr_setpgroup(&attributes, 0);
    }
    if (posix_spawn(&pid_, args[0], nullptr, &attributes, args.data(), environ) != 0) pid_ = -1;
    posix_spawnattr_destroy(&attributes);
  }
  ~ChildProcess() { stop(); }
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;
  ChildProcess(ChildProcess&& other) noexcept : pid_(other.pid_), status_(other.status_), group_(other.group_) {
    other.pid_ = -1;
  }
  bool running() const { return pid_ > 0; }
  /// Waits up to `timeout` s for the process to exit by itself; its status in *status.
  bool waitExit(double timeout, int* status = nullptr) {
    if (pid_ <= 0) return true;
    if (!waitFor([this] { return ::waitpid(pid_, &status_, WNOHANG) == pid_; }, timeout)) return false;
    pid_ = -1;
    if (status) *status = status_;
    return true;
  }
  /// SIGKILL (kill -9: no clean-up, as a crash or the OOM killer), and reaped.
  void killHard() {
    if (pid_ <= 0) return;
    signal(SIGKILL);
    ::waitpid(pid_, &status_, 0);
    pid_ = -1;
  }
  /// SIGINT, then waits up to `timeout` s before SIGKILL. Returns the exit status.
  int stop(double timeout = 10.0) {
    if (pid_ <= 0) return status_;
    signal(SIGINT);
    const bool exited = waitFor([this] { return ::waitpid(pid_, &status_, WNOHANG) == pid_; }, timeout);
    if (!exited) {
      signal(SIGKILL);
      ::waitpid(pid_, &status_, 0);
    }
    if (group_) ::kill(-pid_, SIGKILL);  // what the leader left behind
    pid_ = -1;
    return status_;
  }

 private:
  void signal(int number) { ::kill(group_ ? -pid_ : pid_, number); }
  pid_t pid_ = -1;
  int status_ = -1;
  bool group_ = false;
};

/// Nodes subscribed to `topic`, from the master's system state.
inline std::vector<std::string> subscribersOf(const std::string& topic) {
  XmlRpc::XmlRpcValue request, response, payload;
  request[0] = ros::this_node::getName();
  std::vector<std::string> nodes;
  if (!ros::master::execute("getSystemState", request, response, payload, false)) return nodes;
  XmlRpc::XmlRpcValue& subscriptions = payload[1];
  for (int i = 0; i < subscriptions.size(); ++i)
    if (static_cast<std::string>(subscriptions[i][0]) == topic)
      for (int j = 0; j < subscriptions[i][1].size(); ++j) nodes.push_back(subscriptions[i][1][j]);
  return nodes;
}

/// main() of a rostest: gtest and ROS set up, a spinner, and (when `tf` is given) a tf
/// buffer with its listener that *tf points to while the tests run.
inline int runRosTests(int argc, char** argv, const std::string& node_name, tf2_ros::Buffer** tf = nullptr) {
  ::testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, node_name);
  ros::NodeHandle nh;
  ros::AsyncSpinner spinner(2);
  spinner.start();
  tf2_ros::Buffer buffer;
  tf2_ros::TransformListener listener(buffer);
  if (tf) *tf = &buffer;
  const int status = RUN_ALL_TESTS();
  ros::shutdown();
  return status;
}

}  // namespace rostest_helpers
}  // namespace marionette_morph
