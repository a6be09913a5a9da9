// The one place where the morphing core meets ROS messages: read*Msg (message ->
// core, validating and naming the field at fault) and create*Msg (core -> message).
// Positions are in the model's world frame (header.frame_id), SI units throughout.
#pragma once

#include <XmlRpcValue.h>
#include <ros/time.h>
#include <sensor_msgs/JointState.h>
#include <std_msgs/ColorRGBA.h>
#include <trajectory_msgs/JointTrajectory.h>

#include <map>
#include <string>
#include <vector>

#include "marionette_morph/MorphAction.h"
#include "marionette_morph/SkeletonTrajectory.h"
#include "marionette_morph/StringTrajectory.h"
#include "marionette_morph/io/morph_job.hpp"
#include "marionette_morph/mapping/skeleton.hpp"

namespace marionette_morph {

/// A source motion from a goal's JointTrajectory. Throws MorphError naming the fault
/// and where (`where` prefixes every message, e.g. "goal.source"): no points, no or
/// empty or repeated joint names, a point whose positions (or, if given, velocities)
/// do not match the names, time_from_start not strictly increasing, NaN or Inf.
SourceMotion readSourceMotionMsg(const trajectory_msgs::JointTrajectory& msg, const std::string& where);

/// A source motion from a sequence of JointState messages (e.g. a rosbag), at the
/// given times (s; e.g. header stamps, or receive times where stamps are zero).
/// Every message must carry the joints of the first (in any order).
SourceMotion readJointStateMsgs(const std::vector<sensor_msgs::JointState>& msgs, const std::vector<double>& times,
                                const std::string& where);

/// The source motion as a goal trajectory (positions only, time_from_start from 0).
trajectory_msgs::JointTrajectory createSourceTrajectoryMsg(const SourceMotion& motion);

/// The admissible trajectory over every configuration variable of the model:
/// positions, velocities, accelerations at the result's samples.
trajectory_msgs::JointTrajectory createAdmissibleTrajectoryMsg(const Model& model, const SampledResult& result,
                                                               const ros::Time& stamp, const std::string& frame_id);

/// What the map asked for, in the same layout (desired positions, velocities, and
/// accelerations of every configuration variable).
trajectory_msgs::JointTrajectory createDesiredTrajectoryMsg(const Model& model, const SampledResult& result,
                                                            const ros::Time& stamp, const std::string& frame_id);

/// The string side: per sample and string its control point (world frame), length,
/// their rates, the inputs, the tension and the hook.
StringTrajectory createStringTrajectoryMsg(const Model& model, const SampledResult& result, const ros::Time& stamp,
                                           const std::string& frame_id);

SkeletonTrajectory createSkeletonTrajectoryMsg(const Skeleton& skeleton, const ros::Time& stamp,
                                               const std::string& frame_id);

/// A skeleton from a message (e.g. a goal's source_skeleton). Throws MorphError naming
/// the field: odd segment list, an index past the points, a frame whose point count
/// differs from point_names, times not strictly increasing, NaN or Inf.
Skeleton readSkeletonMsg(const SkeletonTrajectory& msg, const std::string& where);

/// What a morph server accepts in a goal, and the parameters that set each bound
/// (named in the refusals).
struct GoalLimits {
  double max_horizon = 120.0;     ///< s
  int max_source_points = 100000;
  double max_wall_time = 600.0;   ///< s; 0: none
  bool strict_joints = true;      ///< refuse source joints the map does not read
  std::string max_horizon_parameter = "max_horizon";
  std::string max_source_points_parameter = "max_source_points";
  std::string max_wall_time_parameter = "max_wall_time";
};

/// A goal read and checked, ready for the optimizer.
struct MorphJobInput {
  MorphConfig config;   ///< the model's, with the goal's map and overrides
  SourceMotion motion;
  MorphProblem problem;
  Skeleton source_skeleton;  ///< the goal's (no frames: none given)
};

/// Reads a Morph goal against the served models and the limits. Throws MorphError
/// naming the field at fault ("goal.model: ...", "goal.source.points[5]...", a limit
/// and its parameter); never reads a file a goal names (models and maps are names).
MorphJobInput readMorphGoal(const MorphGoal& goal, const std::map<std::string, MorphConfig>& configs,
                            const GoalLimits& limits);

/// Feedback of a running goal: one optimizer iteration (state "running").
MorphFeedback createFeedbackMsg(const IterationReport& report);
/// Feedback of a goal waiting in the server's queue: its place (1: next).
MorphFeedback createQueuedFeedbackMsg(int queue_position);

/// The action result's error_code of a solver status.
int errorCodeOf(SolverStatus status);

/// The optimizer's outcome as an action result (error_code from the status; the
/// trajectory messages are filled by the caller).
/// A string's colour in rviz by its tension margin (N, tension - min_tension): red at or
/// below min_tension, through yellow, to green at a margin of max(10 min_tension, 1 N)
/// and above.
std_msgs::ColorRGBA createTensionMarginColor(double tension_margin, double min_tension);

MorphResult createResultMsg(const SolverResult& result, const SampledResult& samples);

/// Back from a result to samples over the model (states, accelerations, inputs,
/// tensions; and the desired ones if the result carries them), e.g. to write the
/// CLI's files from an action result. Throws MorphError if it does not match the model.
SampledResult readResultMsg(const Model& model, const MorphResult& result);

/// A ROS parameter tree as YAML text (flow style), so configuration loaded with
/// rosparam goes through the same parser (and errors) as a YAML file.
std::string xmlRpcToYaml(XmlRpc::XmlRpcValue& value);

}  // namespace marionette_morph
