// The morph action server: validates goals, runs the optimizer on one worker thread,
// reports every iteration as action feedback, and publishes a successful result on
// latched topics.
//
// Interface (relative to the node's private namespace, e.g. /morph_server/):
//   action  morph                  marionette_morph/Morph
//   topic   admissible_trajectory  trajectory_msgs/JointTrajectory (latched)
//   topic   string_setpoints       marionette_morph/StringTrajectory (latched)
//   topic   source_skeleton        marionette_morph/SkeletonTrajectory (latched)
// Parameters:
//   models/<name>   the model's configuration (map, weights, optimizer; the layout of
//                   config/paper_arm.yaml); absent: every package model that has a
//                   morph configuration config/<name>.yaml
//   max_horizon     longest source motion accepted (s, default 120)
//   frame_id        frame of the model's world (default "model_world")
//   strict_joints   reject source joints the map does not use (default true)
//
// Goal policy: a malformed goal is rejected at once (the running goal goes on); a valid
// goal preempts the running one, whose result (the best admissible trajectory so far)
// comes back as preempted; a cancel stops the optimizer within one integrator step.
#pragma once

#include <actionlib/server/action_server.h>
#include <ros/ros.h>

#include <atomic>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "marionette_morph/MorphAction.h"
#include "marionette_morph/io/morph_job.hpp"

namespace marionette_morph {

class MorphServer {
 public:
  using ActionServer = actionlib::ActionServer<MorphAction>;
  using GoalHandle = ActionServer::GoalHandle;

  /// Reads the parameters (throws MorphError on a bad configuration), starts the
  /// worker thread and the action server.
  explicit MorphServer(const ros::NodeHandle& private_nh);
  /// Stops the running optimization and joins the worker.
  ~MorphServer();
  MorphServer(const MorphServer&) = delete;
  MorphServer& operator=(const MorphServer&) = delete;

 private:
  /// A validated goal, ready for the optimizer.
  struct Job {
    GoalHandle goal;
    MorphConfig config;
    SourceMotion motion;
    MorphProblem problem;
    Skeleton source_skeleton;  ///< the goal's (no frames: draw the marionette at the desired pose)
  };

  void onGoal(GoalHandle goal);
  void onCancel(GoalHandle goal);
  /// Builds the job of a goal; throws MorphError naming the fault.
  Job validate(GoalHandle goal) const;
  void workerLoop();
  void run(Job& job);

  ros::NodeHandle nh_;
  std::map<std::string, MorphConfig> configs_;
  double max_horizon_ = 120.0;
  std::string frame_id_ = "model_world";
  bool strict_joints_ = true;
  ros::Publisher trajectory_pub_, strings_pub_, skeleton_pub_;

  std::mutex mutex_;                 // guards pending_, active_, stop_reason_, shutdown_
  std::condition_variable wake_;
  std::optional<Job> pending_;       // accepted, waiting for the worker
  std::optional<GoalHandle> active_;  // being optimized
  std::string stop_reason_;
  bool shutdown_ = false;
  std::atomic<bool> stop_{false};    // the optimizer's cancel flag
  std::thread worker_;
  std::unique_ptr<ActionServer> server_;  // last: its callbacks use everything above
};

}  // namespace marionette_morph
