#include "marionette_morph/ros/morph_server.hpp"

#include <cmath>
#include <fstream>

#include "marionette_morph/mapping/skeleton.hpp"
#include "marionette_morph/ros/conversions.hpp"

namespace marionette_morph {

namespace {
/// A result that carries only an outcome (no trajectory).
MorphResult outcome(int error_code, const std::string& message) {
  MorphResult result;
  result.error_code = error_code;
  result.message = message;
  return result;
}
}  // namespace

MorphServer::MorphServer(const ros::NodeHandle& private_nh) : nh_(private_nh) {
  nh_.param("max_horizon", max_horizon_, max_horizon_);
  nh_.param("frame_id", frame_id_, frame_id_);
  nh_.param("strict_joints", strict_joints_, strict_joints_);
  if (!(max_horizon_ > 0)) throw MorphError(nh_.resolveName("max_horizon") + ": must be > 0 (s)");
  XmlRpc::XmlRpcValue models;
  if (nh_.getParam("models", models)) {
    if (models.getType() != XmlRpc::XmlRpcValue::TypeStruct)
      throw MorphError(nh_.resolveName("models") + ": must map model names to configurations");
    for (auto& [name, value] : models)
      configs_.emplace(name, parseMorphConfig(name, xmlRpcToYaml(value), nh_.resolveName("models/" + name)));
  } else {
    for (const std::string& name : builtinModelNames()) {
      if (!std::ifstream(defaultConfigPath(name)).good()) {
        ROS_WARN("morph_server: model %s has no morph configuration (%s): not served", name.c_str(),
                 defaultConfigPath(name).c_str());
        continue;
      }
      configs_.emplace(name, loadMorphConfig(name));
    }
  }
  if (configs_.empty()) throw MorphError(nh_.resolveName("models") + ": no models configured");
  trajectory_pub_ = nh_.advertise<trajectory_msgs::JointTrajectory>("admissible_trajectory", 1, true);
  strings_pub_ = nh_.advertise<StringTrajectory>("string_setpoints", 1, true);
  skeleton_pub_ = nh_.advertise<SkeletonTrajectory>("source_skeleton", 1, true);
  worker_ = std::thread([this] { workerLoop(); });
  server_ = std::make_unique<ActionServer>(
      nh_, "morph", [this](GoalHandle g) { onGoal(g); }, [this](GoalHandle g) { onCancel(g); }, false);
  server_->start();
  std::string names;
  for (const auto& kv : configs_) names += (names.empty() ? "" : ", ") + kv.first;
  ROS_INFO("morph_server: serving %s (models: %s)", nh_.resolveName("morph").c_str(), names.c_str());
}

MorphServer::~MorphServer() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    shutdown_ = true;
    stop_reason_ = "the server is shutting down";
  }
  stop_ = true;
  wake_.notify_all();
  if (worker_.joinable()) worker_.join();
  server_.reset();
}

MorphServer::Job MorphServer::validate(GoalHandle goal) const {
  const MorphGoal& g = *goal.getGoal();
  std::string known;
  for (const auto& kv : configs_) known += (known.empty() ? "" : ", ") + kv.first;
  if (g.model.empty()) throw MorphError("goal.model: empty (known models: " + known + ")");
  const auto it = configs_.find(g.model);
  if (it == configs_.end()) throw MorphError("goal.model: unknown model '" + g.model + "' (known models: " + known + ")");
  Job job{goal, it->second, {}, {}, {}};
  try {
    job.config.selectMap(g.map);
  } catch (const MorphError& e) {
    throw MorphError(std::string("goal.map: ") + e.what());
  }
  if (g.max_iterations < 0) throw MorphError("goal.max_iterations: must be >= 0 (0 = the server's limit)");
  if (g.max_iterations > 0) job.config.options.max_iterations = g.max_iterations;
  if (!(g.tolerance >= 0) || !std::isfinite(g.tolerance))
    throw MorphError("goal.tolerance: must be a finite number >= 0 (0 = the server's tolerance)");
  if (g.tolerance > 0) job.config.options.tolerance = g.tolerance;
  if (!g.initial_guess.empty() && !isInitialGuess(g.initial_guess))
    throw MorphError("goal.initial_guess: unknown '" + g.initial_guess +
                     "' (\"given\", \"string_tracking\" or \"\" for the server's)");
  if (!g.initial_guess.empty()) job.config.options.initial_guess = g.initial_guess;
  job.motion = readSourceMotionMsg(g.source, "goal.source");
  if (job.motion.duration() > max_horizon_) {
    char text[160];
    std::snprintf(text, sizeof(text), "goal.source: horizon %.3f s is beyond the maximum %.3f s (parameter %s)",
                  job.motion.duration(), max_horizon_, nh_.resolveName("max_horizon").c_str());
    throw MorphError(text);
  }
  validateMap(*job.config.model, job.config.map, job.motion);
  if (strict_joints_) checkAllSourceJointsUsed(job.config.map, job.motion);
  job.problem = buildMorphProblem(job.config, job.motion);
  job.source_skeleton = readSkeletonMsg(g.source_skeleton, "goal.source_skeleton");
  return job;
}

void MorphServer::onGoal(GoalHandle goal) {
  std::optional<Job> job;
  try {
    job = validate(goal);
  } catch (const std::exception& e) {
    ROS_WARN("morph_server: goal rejected: %s", e.what());
    goal.setRejected(outcome(MorphResult::INVALID_GOAL, e.what()), e.what());
    return;
  }
  goal.setAccepted("valid goal: " + std::to_string(job->motion.times.size()) + " source samples over " +
                   std::to_string(job->motion.duration()) + " s");
  std::optional<Job> replaced;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (pending_) replaced = std::move(pending_);
    pending_ = std::move(job);
    if (active_) {
      stop_reason_ = "preempted by a newer goal";
      stop_ = true;
    }
  }
  wake_.notify_all();
  if (replaced) {
    const std::string text = "replaced by a newer goal before it started";
    replaced->goal.setCanceled(outcome(MorphResult::PREEMPTED, text), text);
  }
}

void MorphServer::onCancel(GoalHandle goal) {
  std::optional<Job> cancelled;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (pending_ && pending_->goal == goal) {
      cancelled = std::move(pending_);
      pending_.reset();
    } else if (active_ && *active_ == goal) {
      stop_reason_ = "cancelled by the client";
      stop_ = true;
    }
  }
  if (cancelled) {
    const std::string text = "cancelled before it started";
    cancelled->goal.setCanceled(outcome(MorphResult::PREEMPTED, text), text);
  }
}

void MorphServer::workerLoop() {
  for (;;) {
    std::optional<Job> job;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [this] { return shutdown_ || pending_.has_value(); });
      if (shutdown_) break;
      job = std::move(pending_);
      pending_.reset();
      active_ = job->goal;
      stop_ = false;
      stop_reason_.clear();
    }
    try {
      run(*job);
    } catch (const std::exception& e) {
      const std::string text = std::string("the morph failed: ") + e.what();
      ROS_ERROR("morph_server: %s", text.c_str());
      job->goal.setAborted(outcome(MorphResult::OPTIMIZER_FAILED, text), text);
    }
    std::lock_guard<std::mutex> lock(mutex_);
    active_.reset();
  }
  // Shutting down: answer what is still waiting.
  std::optional<Job> left;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    left = std::move(pending_);
    pending_.reset();
  }
  if (left) {
    const std::string text = "the server is shutting down";
    left->goal.setCanceled(outcome(MorphResult::PREEMPTED, text), text);
  }
}

void MorphServer::run(Job& job) {
  GoalHandle& goal = job.goal;
  const Model& model = *job.problem.model;
  ROS_INFO("morph_server: morphing %zu samples (%.3f s) onto %s with map %s", job.motion.times.size(),
           job.motion.duration(), model.name().c_str(), job.config.map.name.c_str());
  ProntoSolver solver(job.problem, job.config.options);
  const TrajectoryPair initial = constantTrajectory(job.problem.start_time, job.problem.end_time,
                                                    job.problem.initial_state, Vector::Zero(model.numInput()));
  SolverResult result =
      solver.solve(initial, [&goal](const IterationReport& r) { goal.publishFeedback(createFeedbackMsg(r)); }, &stop_);
  result.message += unsmoothedSourceHint(job.config, result);
  if (result.trajectory.x.empty()) {
    const std::string text = "no admissible trajectory: " + result.message;
    goal.setAborted(outcome(MorphResult::OPTIMIZER_FAILED, text), text);
    return;
  }
  const SampledResult samples = sampleResult(job.problem, result.trajectory);
  const ros::Time stamp = ros::Time::now();
  MorphResult msg = createResultMsg(result, samples);
  msg.trajectory = createAdmissibleTrajectoryMsg(model, samples, stamp, frame_id_);
  msg.desired = createDesiredTrajectoryMsg(model, samples, stamp, frame_id_);
  msg.strings = createStringTrajectoryMsg(model, samples, stamp, frame_id_);
  const Matrix desired_configurations = samples.desired_states.leftCols(model.numConfiguration());
  msg.source_skeleton = createSkeletonTrajectoryMsg(
      job.source_skeleton.frames.size() >= 2 ? job.source_skeleton
                                             : bodySkeleton(model, samples.times, desired_configurations),
      stamp, frame_id_);
  std::string reason;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    reason = stop_reason_;
  }
  if (result.status == SolverStatus::kCancelled) {  // createResultMsg: error_code PREEMPTED
    msg.message = (reason.empty() ? "stopped" : reason) + ": " + msg.message;
    ROS_INFO("morph_server: %s", msg.message.c_str());
    goal.setCanceled(msg, msg.message);
  } else if (result.converged()) {
    trajectory_pub_.publish(msg.trajectory);
    strings_pub_.publish(msg.strings);
    skeleton_pub_.publish(msg.source_skeleton);
    ROS_INFO("morph_server: %s", msg.message.c_str());
    goal.setSucceeded(msg, msg.message);
  } else {
    ROS_WARN("morph_server: %s", msg.message.c_str());
    goal.setAborted(msg, msg.message);
  }
}

}  // namespace marionette_morph
