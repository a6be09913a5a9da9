// The morph action server: validates goals, runs the optimizer on worker threads,
// reports every iteration as action feedback, and publishes a successful result on
// latched topics.
//
// Interface (relative to the node's private namespace, e.g. /morph_server/):
//   action  morph                  marionette_morph/Morph
//   topic   admissible_trajectory  trajectory_msgs/JointTrajectory (latched)
//   topic   string_setpoints       marionette_morph/StringTrajectory (latched)
//   topic   source_skeleton        marionette_morph/SkeletonTrajectory (latched)
// Parameters:
//   models/<name>      the model's configuration (map, weights, optimizer; the layout of
//                      config/paper_arm.yaml); absent: every package model that has a
//                      morph configuration config/<name>.yaml
//   max_horizon        longest source motion accepted (s, default 120)
//   max_source_points  most points a goal's source may have (default 100000)
//   max_wall_time      optimizer time budget per goal (s, default 600; 0: none); a goal
//                      may ask for less (goal.max_wall_time), not for more
//   goal_policy        "queue" (default) or "preempt", see below
//   max_queued_goals   queue: most goals waiting at once (default 16)
//   workers            goals solved at a time, each on its own thread (default 1)
//   frame_id           frame of the model's world (default "model_world")
//   strict_joints      reject source joints the map does not use (default true)
//
// Goal policy: a malformed goal is rejected at once (nothing else changes). With
// "queue" a valid goal waits its turn: goals run in arrival order, `workers` at a time;
// a queued goal's feedback says "queued" and its place, and a goal beyond
// max_queued_goals waiting ones is rejected, naming the limit. With "preempt" (one
// user driving the server interactively) a valid goal replaces every waiting goal and
// stops every running one, whose result (the best admissible trajectory so far) comes
// back preempted. A cancel ends a waiting goal at once and stops a running one within
// one integrator step.
#pragma once

#include <actionlib/server/action_server.h>
#include <ros/ros.h>

#include <atomic>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "marionette_morph/MorphAction.h"
#include "marionette_morph/ros/conversions.hpp"

namespace marionette_morph {

class MorphServer {
 public:
  using ActionServer = actionlib::ActionServer<MorphAction>;
  using GoalHandle = ActionServer::GoalHandle;

  /// Reads the parameters (throws MorphError on a bad configuration), starts the
  /// worker threads and the action server.
  explicit MorphServer(const ros::NodeHandle& private_nh);
  /// Stops the running optimizations, answers the waiting goals and joins the workers.
  ~MorphServer();
  MorphServer(const MorphServer&) = delete;
  MorphServer& operator=(const MorphServer&) = delete;

 private:
  /// A validated goal, ready for the optimizer (its source skeleton without frames:
  /// the marionette is drawn at the desired pose).
  struct Job {
    GoalHandle goal;
    MorphJobInput input;
  };
  /// One worker thread and the goal it runs.
  struct Worker {
    std::thread thread;
    std::optional<GoalHandle> goal;  ///< being optimized (guarded by mutex_)
    std::string stop_reason;         ///< why stop was set (guarded by mutex_)
    std::atomic<bool> stop{false};   ///< the optimizer's cancel flag
  };
  enum class GoalPolicy { kQueue, kPreempt };

  void readLimits();
  void onGoal(GoalHandle goal);
  void onCancel(GoalHandle goal);
  void workerLoop(Worker& worker);
  void run(Job& job, Worker& worker);
  /// The waiting goals and their places (1: next), to tell them after the queue moved.
  std::vector<std::pair<GoalHandle, int>> queuePlaces() const;

  ros::NodeHandle nh_;
  std::map<std::string, MorphConfig> configs_;
  GoalLimits limits_;
  GoalPolicy policy_ = GoalPolicy::kQueue;
  int max_queued_goals_ = 16;
  int worker_count_ = 1;
  std::string frame_id_ = "model_world";
  ros::Publisher trajectory_pub_, strings_pub_, skeleton_pub_;

  // Lock order: actionlib calls onGoal and onCancel holding its own lock, and they take
  // mutex_; so a worker never calls into actionlib (a goal handle's set*, feedback)
  // while it holds mutex_.
  mutable std::mutex mutex_;  // guards queue_, shutdown_, and each worker's goal and stop_reason
  std::condition_variable wake_;
  std::deque<std::unique_ptr<Job>> queue_;  // accepted, waiting for a worker, in arrival order
  bool shutdown_ = false;
  std::vector<std::unique_ptr<Worker>> workers_;
  std::unique_ptr<ActionServer> server_;  // last: its callbacks use everything above
};

}  // namespace marionette_morph
