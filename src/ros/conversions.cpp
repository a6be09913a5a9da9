#include "marionette_morph/ros/conversions.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <sstream>

namespace marionette_morph {

namespace {
std::string index(const std::string& field, size_t i) { return field + "[" + std::to_string(i) + "]"; }

std::string seconds(double t) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.6g s", t);
  return buffer;
}

void checkNames(const std::vector<std::string>& names, const std::string& where) {
  if (names.empty()) throw MorphError(where + ".joint_names: empty (no source joints)");
  std::set<std::string> seen;
  for (size_t j = 0; j < names.size(); ++j) {
    if (names[j].empty()) throw MorphError(index(where + ".joint_names", j) + ": empty name");
    if (!seen.insert(names[j]).second)
      throw MorphError(index(where + ".joint_names", j) + ": joint '" + names[j] + "' is repeated");
  }
}

void checkValues(const std::vector<double>& values, const std::vector<std::string>& names, const std::string& where) {
  if (values.size() != names.size())
    throw MorphError(where + ": " + std::to_string(values.size()) + " values for " + std::to_string(names.size()) +
                     " joint names");
  for (size_t j = 0; j < values.size(); ++j)
    if (!std::isfinite(values[j]))
      throw MorphError(index(where, j) + " (" + names[j] + "): " + (std::isnan(values[j]) ? "NaN" : "Inf"));
}

geometry_msgs::Point point(const Vector3& p) {
  geometry_msgs::Point m;
  m.x = p.x();
  m.y = p.y();
  m.z = p.z();
  return m;
}

geometry_msgs::Vector3 vector3(const Vector3& v) {
  geometry_msgs::Vector3 m;
  m.x = v.x();
  m.y = v.y();
  m.z = v.z();
  return m;
}
}  // namespace

SourceMotion readSourceMotionMsg(const trajectory_msgs::JointTrajectory& msg, const std::string& where) {
  checkNames(msg.joint_names, where);
  if (msg.points.empty()) throw MorphError(where + ".points: empty trajectory (no points)");
  if (msg.points.size() < 2)
    throw MorphError(where + ".points: needs at least two points, has " + std::to_string(msg.points.size()));
  SourceMotion motion;
  motion.origin = where;
  motion.joints = msg.joint_names;
  motion.times.resize(msg.points.size());
  motion.positions.resize(msg.points.size(), msg.joint_names.size());
  for (size_t k = 0; k < msg.points.size(); ++k) {
    const trajectory_msgs::JointTrajectoryPoint& p = msg.points[k];
    const std::string at = index(where + ".points", k);
    checkValues(p.positions, msg.joint_names, at + ".positions");
    if (!p.velocities.empty()) checkValues(p.velocities, msg.joint_names, at + ".velocities");
    const double t = p.time_from_start.toSec();
    if (k > 0 && !(t > motion.times[k - 1]))
      throw MorphError(at + ".time_from_start (" + seconds(t) + "): not after the previous point's (" +
                       seconds(motion.times[k - 1]) + "); times must be strictly increasing");
    motion.times[k] = t;
    for (size_t j = 0; j < p.positions.size(); ++j) motion.positions(k, j) = p.positions[j];
  }
  validateSourceMotion(motion);
  return motion;
}

SourceMotion readJointStateMsgs(const std::vector<sensor_msgs::JointState>& msgs, const std::vector<double>& times,
                                const std::string& where) {
  if (msgs.empty()) throw MorphError(where + ": no JointState messages");
  if (times.size() != msgs.size()) throw MorphError(where + ": one time per message is needed");
  SourceMotion motion;
  motion.origin = where;
  motion.joints = msgs.front().name;
  checkNames(motion.joints, where + " message 0");
  motion.times.resize(msgs.size());
  motion.positions.resize(msgs.size(), motion.joints.size());
  for (size_t k = 0; k < msgs.size(); ++k) {
    const std::string at = where + " message " + std::to_string(k);
    const sensor_msgs::JointState& m = msgs[k];
    checkNames(m.name, at);
    checkValues(m.position, m.name, at + ".position");
    if (m.name.size() != motion.joints.size())
      throw MorphError(at + ": " + std::to_string(m.name.size()) + " joints, the first message has " +
                       std::to_string(motion.joints.size()));
    for (size_t j = 0; j < m.name.size(); ++j) {
      const int column = motion.jointIndex(m.name[j]);
      if (column < 0) throw MorphError(index(at + ".name", j) + ": joint '" + m.name[j] + "' is not in the first message");
      motion.positions(k, column) = m.position[j];
    }
    motion.times[k] = times[k] - times.front();
    if (k > 0 && !(motion.times[k] > motion.times[k - 1]))
      throw MorphError(at + ": time " + seconds(motion.times[k]) + " is not after the previous message's (" +
                       seconds(motion.times[k - 1]) + ")");
  }
  validateSourceMotion(motion);
  return motion;
}

trajectory_msgs::JointTrajectory createSourceTrajectoryMsg(const SourceMotion& motion) {
  trajectory_msgs::JointTrajectory msg;
  msg.joint_names = motion.joints;
  msg.points.resize(motion.times.size());
  for (size_t k = 0; k < motion.times.size(); ++k) {
    msg.points[k].time_from_start = ros::Duration(motion.times[k] - motion.times.front());
    msg.points[k].positions.resize(motion.joints.size());
    for (size_t j = 0; j < motion.joints.size(); ++j) msg.points[k].positions[j] = motion.positions(k, j);
  }
  return msg;
}

namespace {
trajectory_msgs::JointTrajectory configurationTrajectory(const Model& model, const std::vector<double>& times,
                                                         const Matrix& states, const Matrix& accelerations,
                                                         const ros::Time& stamp, const std::string& frame_id) {
  const int nq = model.numConfiguration();
  trajectory_msgs::JointTrajectory msg;
  msg.header.stamp = stamp;
  msg.header.frame_id = frame_id;
  msg.joint_names = model.configurationNames();
  msg.points.resize(times.size());
  for (size_t k = 0; k < times.size(); ++k) {
    trajectory_msgs::JointTrajectoryPoint& p = msg.points[k];
    p.time_from_start = ros::Duration(times[k] - times.front());
    p.positions.resize(nq);
    p.velocities.resize(nq);
    p.accelerations.resize(nq);
    for (int i = 0; i < nq; ++i) {
      p.positions[i] = states(k, i);
      p.velocities[i] = states(k, nq + i);
      p.accelerations[i] = accelerations(k, i);
    }
  }
  return msg;
}

/// Reads a configuration trajectory over the model's variables into states and
/// accelerations (samples x 2nq, samples x nq).
void readConfigurationTrajectory(const Model& model, const trajectory_msgs::JointTrajectory& traj,
                                 const std::string& where, std::vector<double>& times, Matrix& states,
                                 Matrix& accelerations) {
  const int nq = model.numConfiguration();
  std::vector<int> column(nq, -1);
  for (size_t j = 0; j < traj.joint_names.size(); ++j) {
    const int i = model.configurationIndex(traj.joint_names[j]);
    if (i < 0) throw MorphError(where + ": '" + traj.joint_names[j] + "' is not a variable of " + model.name());
    column[i] = static_cast<int>(j);
  }
  for (int i = 0; i < nq; ++i)
    if (column[i] < 0) throw MorphError(where + ": no '" + model.configurationNames()[i] + "'");
  const size_t n = traj.points.size();
  times.resize(n);
  states.resize(n, 2 * nq);
  accelerations.resize(n, nq);
  for (size_t k = 0; k < n; ++k) {
    const trajectory_msgs::JointTrajectoryPoint& p = traj.points[k];
    if (p.positions.size() != traj.joint_names.size() || p.velocities.size() != traj.joint_names.size() ||
        p.accelerations.size() != traj.joint_names.size())
      throw MorphError(index(where + ".points", k) + ": positions, velocities and accelerations must match joint_names");
    times[k] = p.time_from_start.toSec();
    for (int i = 0; i < nq; ++i) {
      states(k, i) = p.positions[column[i]];
      states(k, nq + i) = p.velocities[column[i]];
      accelerations(k, i) = p.accelerations[column[i]];
    }
  }
}
}  // namespace

trajectory_msgs::JointTrajectory createAdmissibleTrajectoryMsg(const Model& model, const SampledResult& result,
                                                               const ros::Time& stamp, const std::string& frame_id) {
  return configurationTrajectory(model, result.times, result.states, result.accelerations, stamp, frame_id);
}

trajectory_msgs::JointTrajectory createDesiredTrajectoryMsg(const Model& model, const SampledResult& result,
                                                            const ros::Time& stamp, const std::string& frame_id) {
  return configurationTrajectory(model, result.times, result.desired_states, result.desired_accelerations, stamp,
                                 frame_id);
}

StringTrajectory createStringTrajectoryMsg(const Model& model, const SampledResult& result, const ros::Time& stamp,
                                           const std::string& frame_id) {
  const int nq = model.numConfiguration(), nb = model.numBodies(), ns = model.numStrings();
  StringTrajectory msg;
  msg.header.stamp = stamp;
  msg.header.frame_id = frame_id;
  msg.model = model.name();
  msg.points.resize(result.times.size());
  for (size_t k = 0; k < result.times.size(); ++k) {
    StringTrajectoryPoint& p = msg.points[k];
    p.time_from_start = ros::Duration(result.times[k] - result.times.front());
    const Vector q = result.states.row(k).head(nq).transpose();
    const std::vector<Vector3> drawing = drawingPoints(model, q);
    p.strings.resize(ns);
    for (int s = 0; s < ns; ++s) {
      StringState& st = p.strings[s];
      st.name = model.stringNames()[s];
      Vector3 anchor = model.description().strings[s].anchor_constants, rate = Vector3::Zero(), acc = Vector3::Zero();
      const std::array<int, 3>& axes = model.stringAnchorIndex(s);
      for (int a = 0; a < 3; ++a)
        if (axes[a] >= 0) {
          anchor[a] = result.states(k, axes[a]);
          rate[a] = result.states(k, nq + axes[a]);
          acc[a] = result.accelerations(k, axes[a]);
        }
      st.control_point = point(anchor);
      st.control_point_velocity = vector3(rate);
      st.control_point_acceleration = vector3(acc);
      const int l = model.stringLengthIndex(s);
      st.length = result.states(k, l);
      st.length_rate = result.states(k, nq + l);
      st.length_acceleration = result.accelerations(k, l);
      st.tension = result.tensions(k, s);
      st.min_tension = model.description().strings[s].min_tension;
      st.tension_margin = st.tension - st.min_tension;
      st.hook = point(drawing[nb + 2 * s]);
    }
  }
  return msg;
}

SkeletonTrajectory createSkeletonTrajectoryMsg(const Skeleton& skeleton, const ros::Time& stamp,
                                               const std::string& frame_id) {
  SkeletonTrajectory msg;
  msg.header.stamp = stamp;
  msg.header.frame_id = frame_id;
  msg.point_names = skeleton.point_names;
  for (const auto& [a, b] : skeleton.segments) {
    msg.segments.push_back(static_cast<uint32_t>(a));
    msg.segments.push_back(static_cast<uint32_t>(b));
  }
  msg.frames.resize(skeleton.frames.size());
  for (size_t k = 0; k < skeleton.frames.size(); ++k) {
    msg.frames[k].time_from_start = ros::Duration(skeleton.times[k] - skeleton.times.front());
    for (const Vector3& p : skeleton.frames[k]) msg.frames[k].points.push_back(point(p));
  }
  return msg;
}

Skeleton readSkeletonMsg(const SkeletonTrajectory& msg, const std::string& where) {
  Skeleton s;
  s.point_names = msg.point_names;
  const size_t np = msg.point_names.size();
  if (msg.segments.size() % 2 != 0) throw MorphError(where + ".segments: needs pairs of point indices");
  for (size_t i = 0; i < msg.segments.size(); i += 2) {
    if (msg.segments[i] >= np || msg.segments[i + 1] >= np)
      throw MorphError(index(where + ".segments", i) + ": index past the " + std::to_string(np) + " points");
    s.segments.emplace_back(static_cast<int>(msg.segments[i]), static_cast<int>(msg.segments[i + 1]));
  }
  for (size_t k = 0; k < msg.frames.size(); ++k) {
    const SkeletonFrame& f = msg.frames[k];
    const std::string at = index(where + ".frames", k);
    if (f.points.size() != np)
      throw MorphError(at + ".points: " + std::to_string(f.points.size()) + " points for " + std::to_string(np) + " names");
    const double t = f.time_from_start.toSec();
    if (k > 0 && !(t > s.times.back())) throw MorphError(at + ".time_from_start: not after the previous frame's");
    std::vector<Vector3> points;
    for (const geometry_msgs::Point& p : f.points) {
      if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) throw MorphError(at + ".points: NaN or Inf");
      points.emplace_back(p.x, p.y, p.z);
    }
    s.times.push_back(t);
    s.frames.push_back(std::move(points));
  }
  return s;
}

MorphJobInput readMorphGoal(const MorphGoal& g, const std::map<std::string, MorphConfig>& configs,
                            const GoalLimits& limits) {
  std::string known;
  for (const auto& kv : configs) known += (known.empty() ? "" : ", ") + kv.first;
  if (g.model.empty()) throw MorphError("goal.model: empty (known models: " + known + ")");
  if (!isPlainName(g.model))
    throw MorphError("goal.model: '" + g.model + "' is not a model name (1 to 64 letters, digits, '_' and '-'; never a path)");
  const auto it = configs.find(g.model);
  if (it == configs.end()) throw MorphError("goal.model: unknown model '" + g.model + "' (known models: " + known + ")");
  if (!g.map.empty() && !isPlainName(g.map))
    throw MorphError("goal.map: '" + g.map + "' is not a map name (1 to 64 letters, digits, '_' and '-'; never a path)");
  MorphJobInput job{it->second, {}, {}, {}};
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
  char text[240];
  if (!(g.max_wall_time >= 0) || !std::isfinite(g.max_wall_time))
    throw MorphError("goal.max_wall_time: must be a finite time >= 0 (s; 0 = the server's)");
  if (limits.max_wall_time > 0 && g.max_wall_time > limits.max_wall_time) {
    std::snprintf(text, sizeof text, "goal.max_wall_time: %g s is beyond the server's limit of %g s (parameter %s)",
                  g.max_wall_time, limits.max_wall_time, limits.max_wall_time_parameter.c_str());
    throw MorphError(text);
  }
  // The budget: the goal's, else the server's, and never more than the model's own option.
  double budget = g.max_wall_time > 0 ? g.max_wall_time : limits.max_wall_time;
  const double configured = job.config.options.max_wall_time;
  if (configured > 0 && (budget == 0 || configured < budget)) budget = configured;
  job.config.options.max_wall_time = budget;
  if (g.source.points.size() > static_cast<size_t>(limits.max_source_points)) {
    std::snprintf(text, sizeof text, "goal.source.points: %zu points are beyond the limit of %d (parameter %s)",
                  g.source.points.size(), limits.max_source_points, limits.max_source_points_parameter.c_str());
    throw MorphError(text);
  }
  job.motion = readSourceMotionMsg(g.source, "goal.source");
  if (job.motion.duration() > limits.max_horizon) {
    std::snprintf(text, sizeof text, "goal.source: horizon %.3f s is beyond the maximum %.3f s (parameter %s)",
                  job.motion.duration(), limits.max_horizon, limits.max_horizon_parameter.c_str());
    throw MorphError(text);
  }
  validateMap(*job.config.model, job.config.map, job.motion);
  if (limits.strict_joints) checkAllSourceJointsUsed(job.config.map, job.motion);
  job.problem = buildMorphProblem(job.config, job.motion);
  job.source_skeleton = readSkeletonMsg(g.source_skeleton, "goal.source_skeleton");
  return job;
}

MorphFeedback createFeedbackMsg(const IterationReport& report) {
  MorphFeedback fb;
  fb.state = "running";
  fb.queue_position = 0;
  fb.iteration = report.iteration;
  fb.cost = report.cost;
  fb.descent = report.descent;
  fb.method = toString(report.method);
  fb.step = report.step;
  fb.elapsed = report.elapsed_s;
  return fb;
}

MorphFeedback createQueuedFeedbackMsg(int queue_position) {
  MorphFeedback fb;
  fb.state = "queued";
  fb.queue_position = queue_position;
  return fb;
}

int errorCodeOf(SolverStatus status) {
  switch (status) {
    case SolverStatus::kConverged: return MorphResult::SUCCESSFUL;
    case SolverStatus::kIterationLimit: return MorphResult::NOT_CONVERGED;
    case SolverStatus::kLineSearchFailed: return MorphResult::LINE_SEARCH_FAILED;
    case SolverStatus::kCancelled: return MorphResult::PREEMPTED;
    case SolverStatus::kFailed: return MorphResult::OPTIMIZER_FAILED;
    case SolverStatus::kTimeLimit: return MorphResult::TIME_LIMIT;
    case SolverStatus::kConstraintsViolated: return MorphResult::CONSTRAINTS_VIOLATED;
  }
  return MorphResult::OPTIMIZER_FAILED;
}

std_msgs::ColorRGBA createTensionMarginColor(double tension_margin, double min_tension) {
  const double full = std::max(10.0 * min_tension, 1.0);
  const double f = std::isfinite(tension_margin) ? std::clamp(tension_margin / full, 0.0, 1.0) : 0.0;
  std_msgs::ColorRGBA c;
  // red (1, 0.1, 0.1) -> yellow (1, 0.85, 0.1) -> green (0.1, 0.8, 0.2)
  c.r = static_cast<float>(f < 0.5 ? 1.0 : 1.0 - 1.8 * (f - 0.5));
  c.g = static_cast<float>(f < 0.5 ? 0.1 + 1.5 * f : 0.85 - 0.1 * (f - 0.5));
  c.b = static_cast<float>(f < 0.5 ? 0.1 : 0.1 + 0.2 * (f - 0.5));
  c.a = 1.0f;
  return c;
}

MorphResult createResultMsg(const SolverResult& result, const SampledResult& samples) {
  MorphResult msg;
  msg.error_code = errorCodeOf(result.status);
  msg.converged = result.converged();
  msg.iterations = result.iterations;
  msg.final_cost = result.cost;
  msg.strings_mode = samples.taut_strings ? "taut" : "bilateral";
  msg.objective = result.objective();
  msg.constraint_cost = result.constraint_cost;
  msg.initial_guess = result.initial_guess;
  for (const IterationReport& r : result.history) msg.cost_history.push_back(r.cost);
  msg.wall_time = result.wall_time_s;
  msg.max_loop_residual = samples.max_loop_residual;
  char buffer[256];
  std::snprintf(buffer, sizeof(buffer), "%s after %d iterations: cost %.6g, max loop residual %.2e m; ",
                toString(result.status), result.iterations, result.cost, samples.max_loop_residual);
  msg.message = buffer + result.message;
  return msg;
}

SampledResult readResultMsg(const Model& model, const MorphResult& msg) {
  const int nq = model.numConfiguration(), nd = model.numDynamic(), ns = model.numStrings();
  SampledResult s;
  readConfigurationTrajectory(model, msg.trajectory, "result.trajectory", s.times, s.states, s.accelerations);
  const size_t n = s.times.size();
  if (msg.strings.points.size() != n)
    throw MorphError("result.strings: " + std::to_string(msg.strings.points.size()) + " points, the trajectory has " +
                     std::to_string(n));
  s.inputs = s.accelerations.rightCols(nq - nd);
  s.tensions.resize(n, ns);
  for (size_t k = 0; k < n; ++k) {
    const StringTrajectoryPoint& sp = msg.strings.points[k];
    if (static_cast<int>(sp.strings.size()) != ns)
      throw MorphError(index("result.strings.points", k) + ": " + std::to_string(sp.strings.size()) + " strings, " +
                       model.name() + " has " + std::to_string(ns));
    for (int j = 0; j < ns; ++j) s.tensions(k, j) = sp.strings[j].tension;
  }
  if (msg.desired.points.size() == n) {
    std::vector<double> times;
    readConfigurationTrajectory(model, msg.desired, "result.desired", times, s.desired_states, s.desired_accelerations);
    s.desired_inputs = s.desired_accelerations.rightCols(nq - nd);
  }
  s.max_loop_residual = msg.max_loop_residual;
  return s;
}

std::string xmlRpcToYaml(XmlRpc::XmlRpcValue& value) {
  std::ostringstream out;
  switch (value.getType()) {
    case XmlRpc::XmlRpcValue::TypeBoolean: out << (static_cast<bool>(value) ? "true" : "false"); break;
    case XmlRpc::XmlRpcValue::TypeInt: out << static_cast<int>(value); break;
    case XmlRpc::XmlRpcValue::TypeDouble: {
      char buffer[40];
      std::snprintf(buffer, sizeof(buffer), "%.17g", static_cast<double>(value));
      std::string text = buffer;
      if (text.find_first_of(".eEn") == std::string::npos) text += ".0";  // keep it a float
      out << text;
      break;
    }
    case XmlRpc::XmlRpcValue::TypeString: {
      out << '"';
      for (const char c : static_cast<std::string&>(value)) {
        if (c == '"' || c == '\\') out << '\\';
        out << c;
      }
      out << '"';
      break;
    }
    case XmlRpc::XmlRpcValue::TypeArray: {
      out << '[';
      for (int i = 0; i < value.size(); ++i) out << (i ? ", " : "") << xmlRpcToYaml(value[i]);
      out << ']';
      break;
    }
    case XmlRpc::XmlRpcValue::TypeStruct: {
      out << '{';
      bool first = true;
      for (auto& member : value) {
        XmlRpc::XmlRpcValue key(member.first);
        out << (first ? "" : ", ") << xmlRpcToYaml(key) << ": " << xmlRpcToYaml(member.second);
        first = false;
      }
      out << '}';
      break;
    }
    default: out << "null"; break;
  }
  return out.str();
}

}  // namespace marionette_morph
