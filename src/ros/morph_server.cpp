#include "marionette_morph/ros/morph_server.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>

#include "marionette_morph/io/result_writer.hpp"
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

void cancelWaiting(MorphServer::GoalHandle goal, const std::string& text) {
  goal.setCanceled(outcome(MorphResult::PREEMPTED, text), text);
}
}  // namespace

void MorphServer::readLimits() {
  GoalLimits& l = limits_;
  nh_.param("max_horizon", l.max_horizon, l.max_horizon);
  nh_.param("max_source_points", l.max_source_points, l.max_source_points);
  nh_.param("max_wall_time", l.max_wall_time, l.max_wall_time);
  nh_.param("strict_joints", l.strict_joints, l.strict_joints);
  l.max_horizon_parameter = nh_.resolveName("max_horizon");
  l.max_source_points_parameter = nh_.resolveName("max_source_points");
  l.max_wall_time_parameter = nh_.resolveName("max_wall_time");
  nh_.param("max_queued_goals", max_queued_goals_, max_queued_goals_);
  nh_.param("workers", worker_count_, worker_count_);
  nh_.param("frame_id", frame_id_, frame_id_);
  std::string policy = "queue";
  nh_.param("goal_policy", policy, policy);
  auto name = [this](const char* key) { return nh_.resolveName(key); };
  if (policy == "queue") policy_ = GoalPolicy::kQueue;
  else if (policy == "preempt") policy_ = GoalPolicy::kPreempt;
  else throw MorphError(name("goal_policy") + ": '" + policy + "' is not 'queue' or 'preempt'");
  if (!(l.max_horizon > 0) || !std::isfinite(l.max_horizon)) throw MorphError(name("max_horizon") + ": must be > 0 (s)");
  if (l.max_source_points < 2) throw MorphError(name("max_source_points") + ": must be >= 2");
  if (!(l.max_wall_time >= 0) || !std::isfinite(l.max_wall_time))
    throw MorphError(name("max_wall_time") + ": must be a finite time >= 0 (s; 0: no limit)");
  if (max_queued_goals_ < 0) throw MorphError(name("max_queued_goals") + ": must be >= 0");
  if (worker_count_ < 1 || worker_count_ > 64) throw MorphError(name("workers") + ": must be 1 to 64");
}

MorphServer::MorphServer(const ros::NodeHandle& private_nh) : nh_(private_nh) {
  readLimits();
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
  for (int k = 0; k < worker_count_; ++k) {
    workers_.push_back(std::make_unique<Worker>());
    Worker& worker = *workers_.back();
    worker.thread = std::thread([this, &worker] { workerLoop(worker); });
  }
  server_ = std::make_unique<ActionServer>(
      nh_, "morph", [this](GoalHandle g) { onGoal(g); }, [this](GoalHandle g) { onCancel(g); }, false);
  server_->start();
  std::string names;
  for (const auto& kv : configs_) names += (names.empty() ? "" : ", ") + kv.first;
  ROS_INFO("morph_server: serving %s (models: %s; goal policy %s, %d worker%s)", nh_.resolveName("morph").c_str(),
           names.c_str(), policy_ == GoalPolicy::kQueue ? "queue" : "preempt", worker_count_,
           worker_count_ == 1 ? "" : "s");
}

MorphServer::~MorphServer() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    shutdown_ = true;
    for (auto& worker : workers_) {
      worker->stop_reason = "the server is shutting down";
      worker->stop = true;
    }
  }
  wake_.notify_all();
  for (auto& worker : workers_)
    if (worker->thread.joinable()) worker->thread.join();
  // Answer what is still waiting.
  std::deque<std::unique_ptr<Job>> left;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    left.swap(queue_);
  }
  for (auto& job : left) cancelWaiting(job->goal, "the server is shutting down");
  server_.reset();
}

std::vector<std::pair<MorphServer::GoalHandle, int>> MorphServer::queuePlaces() const {
  std::vector<std::pair<GoalHandle, int>> places;
  for (size_t k = 0; k < queue_.size(); ++k) places.emplace_back(queue_[k]->goal, static_cast<int>(k + 1));
  return places;
}

void MorphServer::onGoal(GoalHandle goal) {
  std::unique_ptr<Job> job;
  try {
    job = std::make_unique<Job>(Job{goal, readMorphGoal(*goal.getGoal(), configs_, limits_)});
  } catch (const std::exception& e) {
    ROS_WARN("morph_server: goal rejected: %s", e.what());
    goal.setRejected(outcome(MorphResult::INVALID_GOAL, e.what()), e.what());
    return;
  }
  const SourceMotion& motion = job->input.motion;
  const std::string accepted = "valid goal: " + std::to_string(motion.times.size()) + " source samples over " +
                               std::to_string(motion.duration()) + " s";
  std::deque<std::unique_ptr<Job>> replaced;
  {
    // Held while the goal is accepted and told its place: a worker takes it only after,
    // so its first running feedback comes after its queued one.
    std::lock_guard<std::mutex> lock(mutex_);
    if (shutdown_) {
      const std::string text = "the server is shutting down";
      goal.setRejected(outcome(MorphResult::SERVER_BUSY, text), text);
      return;
    }
    if (policy_ == GoalPolicy::kQueue) {
      // Goals that would wait for a worker with this one, beside the idle workers.
      long idle = 0;
      for (const auto& worker : workers_) idle += worker->goal ? 0 : 1;
      const long waiting = static_cast<long>(queue_.size()) + 1 - idle;
      if (waiting > max_queued_goals_) {
        const std::string text = "the queue is full: " + std::to_string(waiting - 1) +
                                 " goals are waiting, the limit (parameter " + nh_.resolveName("max_queued_goals") +
                                 "); try again later";
        ROS_WARN("morph_server: goal rejected: %s", text.c_str());
        goal.setRejected(outcome(MorphResult::SERVER_BUSY, text), text);
        return;
      }
    } else {
      replaced.swap(queue_);
      for (auto& worker : workers_)
        if (worker->goal) {
          worker->stop_reason = "preempted by a newer goal";
          worker->stop = true;
        }
    }
    goal.setAccepted(accepted);
    queue_.push_back(std::move(job));
    goal.publishFeedback(createQueuedFeedbackMsg(static_cast<int>(queue_.size())));
  }
  wake_.notify_one();
  for (auto& waiting : replaced) cancelWaiting(waiting->goal, "replaced by a newer goal before it started");
}

void MorphServer::onCancel(GoalHandle goal) {
  std::unique_ptr<Job> cancelled;
  std::vector<std::pair<GoalHandle, int>> places;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto it = queue_.begin(); it != queue_.end(); ++it)
      if ((*it)->goal == goal) {
        cancelled = std::move(*it);
        queue_.erase(it);
        places = queuePlaces();
        break;
      }
    if (!cancelled)
      for (auto& worker : workers_)
        if (worker->goal && *worker->goal == goal) {
          worker->stop_reason = "cancelled by the client";
          worker->stop = true;
        }
  }
  if (!cancelled) return;
  cancelWaiting(cancelled->goal, "cancelled by the client while queued");
  for (auto& [waiting, place] : places) waiting.publishFeedback(createQueuedFeedbackMsg(place));
}

void MorphServer::workerLoop(Worker& worker) {
  for (;;) {
    std::unique_ptr<Job> job;
    std::vector<std::pair<GoalHandle, int>> places;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [this] { return shutdown_ || !queue_.empty(); });
      if (shutdown_) break;
      job = std::move(queue_.front());
      queue_.pop_front();
      worker.goal = job->goal;
      worker.stop = false;
      worker.stop_reason.clear();
      places = queuePlaces();
    }
    for (auto& [waiting, place] : places) waiting.publishFeedback(createQueuedFeedbackMsg(place));
    try {
      run(*job, worker);
    } catch (const std::exception& e) {
      const std::string text = std::string("the morph failed: ") + e.what();
      ROS_ERROR("morph_server: %s", text.c_str());
      job->goal.setAborted(outcome(MorphResult::OPTIMIZER_FAILED, text), text);
    }
    std::lock_guard<std::mutex> lock(mutex_);
    worker.goal.reset();
  }
}

void MorphServer::run(Job& job, Worker& worker) {
  GoalHandle& goal = job.goal;
  MorphJobInput& input = job.input;
  const Model& model = *input.problem.model;
  ROS_INFO("morph_server: morphing %zu samples (%.3f s) onto %s with map %s", input.motion.times.size(),
           input.motion.duration(), model.name().c_str(), input.config.map.name.c_str());
  ProntoSolver solver(input.problem, input.config.options);
  const TrajectoryPair initial = constantTrajectory(input.problem.start_time, input.problem.end_time,
                                                    input.problem.initial_state, Vector::Zero(model.numInput()));
  SolverResult result = solver.solve(
      initial, [&goal](const IterationReport& r) { goal.publishFeedback(createFeedbackMsg(r)); }, &worker.stop);
  result.message += unsmoothedSourceHint(input.config, result);
  if (result.trajectory.x.empty()) {
    const std::string text = "no admissible trajectory: " + result.message;
    const int code = errorCodeOf(result.status);
    if (result.status == SolverStatus::kCancelled)
      goal.setCanceled(outcome(code, text), text);
    else
      goal.setAborted(outcome(code, text), text);
    return;
  }
  const SampledResult samples = sampleResult(input.problem, result.trajectory);
  const ros::Time stamp = ros::Time::now();
  MorphResult msg = createResultMsg(result, samples);
  if (const std::string strings = stringsSummary(model, samples); !strings.empty()) msg.message += "; " + strings;
  msg.trajectory = createAdmissibleTrajectoryMsg(model, samples, stamp, frame_id_);
  msg.desired = createDesiredTrajectoryMsg(model, samples, stamp, frame_id_);
  msg.strings = createStringTrajectoryMsg(model, samples, stamp, frame_id_);
  const Matrix desired_configurations = samples.desired_states.leftCols(model.numConfiguration());
  msg.source_skeleton = createSkeletonTrajectoryMsg(
      input.source_skeleton.frames.size() >= 2 ? input.source_skeleton
                                             : bodySkeleton(model, samples.times, desired_configurations),
      stamp, frame_id_);
  std::string reason;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    reason = worker.stop_reason;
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
