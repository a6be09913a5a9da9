#include "marionette_morph/ros/performance.hpp"

#include <algorithm>
#include <cmath>

#include "marionette_morph/integration/dense_trajectory.hpp"
#include "marionette_morph/ros/conversions.hpp"

namespace marionette_morph {

namespace {
std::string at(const std::string& field, size_t k) { return field + "[" + std::to_string(k) + "]"; }

void checkTimes(std::vector<double>& times, const std::string& where) {
  for (size_t k = 0; k < times.size(); ++k) {
    if (!std::isfinite(times[k])) throw MorphError(at(where, k) + ".time_from_start: not finite");
    if (k > 0 && !(times[k] > times[k - 1]))
      throw MorphError(at(where, k) + ".time_from_start: not after the previous point's");
  }
}

/// Cubic Hermite on [0, h] at fraction s, value and derivative.
void hermite(double y0, double v0, double y1, double v1, double h, double s, double& y, double& v) {
  const double s2 = s * s, s3 = s2 * s;
  y = (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * h * v0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * h * v1;
  v = ((6 * s2 - 6 * s) * y0 + (3 * s2 - 4 * s + 1) * h * v0 + (-6 * s2 + 6 * s) * y1 + (3 * s2 - 2 * s) * h * v1) / h;
}

double lerp(double a, double b, double s) { return a + s * (b - a); }

geometry_msgs::Point lerp(const geometry_msgs::Point& a, const geometry_msgs::Point& b, double s) {
  geometry_msgs::Point p;
  p.x = lerp(a.x, b.x, s);
  p.y = lerp(a.y, b.y, s);
  p.z = lerp(a.z, b.z, s);
  return p;
}

/// Segment k and fraction s of t in times (clamped to the ends).
void locate(const std::vector<double>& times, double t, int& k, double& s) {
  t = std::clamp(t, times.front(), times.back());
  k = findSegment(times, t, 0);
  const double h = times[k + 1] - times[k];
  s = std::clamp((t - times[k]) / h, 0.0, 1.0);
}
}  // namespace

Performance::Performance(const trajectory_msgs::JointTrajectory& trajectory, const StringTrajectory& strings,
                         const SkeletonTrajectory* skeleton) {
  const std::string where = "admissible_trajectory.points";
  if (trajectory.points.size() < 2) throw MorphError(where + ": a performance needs at least two points");
  if (trajectory.joint_names.empty()) throw MorphError("admissible_trajectory.joint_names: empty");
  if (strings.header.stamp != trajectory.header.stamp)
    throw MorphError("string_setpoints.header.stamp: does not match admissible_trajectory's (another morph result)");
  if (strings.points.size() != trajectory.points.size())
    throw MorphError("string_setpoints.points: " + std::to_string(strings.points.size()) + " points, admissible_trajectory has " +
                     std::to_string(trajectory.points.size()));
  frame_id_ = trajectory.header.frame_id;
  joint_names_ = trajectory.joint_names;
  const size_t n = trajectory.points.size(), nj = joint_names_.size();
  times_.resize(n);
  positions_.resize(n, nj);
  velocities_.resize(n, nj);
  for (size_t k = 0; k < n; ++k) {
    const trajectory_msgs::JointTrajectoryPoint& p = trajectory.points[k];
    if (p.positions.size() != nj || p.velocities.size() != nj)
      throw MorphError(at(where, k) + ": positions and velocities must have one value per joint name");
    for (size_t j = 0; j < nj; ++j) {
      if (!std::isfinite(p.positions[j]) || !std::isfinite(p.velocities[j]))
        throw MorphError(at(where, k) + ": joint '" + joint_names_[j] + "' is not finite");
      positions_(k, j) = p.positions[j];
      velocities_(k, j) = p.velocities[j];
    }
    times_[k] = p.time_from_start.toSec();
    if (std::abs(strings.points[k].time_from_start.toSec() - times_[k]) > 1e-9)
      throw MorphError(at("string_setpoints.points", k) + ".time_from_start: differs from admissible_trajectory's");
  }
  checkTimes(times_, where);
  for (const StringState& s : strings.points.front().strings) string_names_.push_back(s.name);
  for (size_t k = 0; k < n; ++k) {
    if (strings.points[k].strings.size() != string_names_.size())
      throw MorphError(at("string_setpoints.points", k) + ".strings: " + std::to_string(strings.points[k].strings.size()) +
                       " strings, the first point has " + std::to_string(string_names_.size()));
    for (size_t s = 0; s < string_names_.size(); ++s)
      if (strings.points[k].strings[s].name != string_names_[s])
        throw MorphError(at(at("string_setpoints.points", k) + ".strings", s) + ".name: '" +
                         strings.points[k].strings[s].name + "', expected '" + string_names_[s] + "'");
  }
  string_points_ = strings.points;
  if (skeleton && skeleton->header.stamp == trajectory.header.stamp && skeleton->frames.size() >= 2)
    skeleton_ = readSkeletonMsg(*skeleton, "source_skeleton");
}

void Performance::sampleJoints(double t, sensor_msgs::JointState& joints) const {
  int k;
  double s;
  locate(times_, t, k, s);
  const double h = times_[k + 1] - times_[k];
  const size_t nj = joint_names_.size();
  joints.name = joint_names_;
  joints.position.resize(nj);
  joints.velocity.resize(nj);
  joints.effort.clear();
  for (size_t j = 0; j < nj; ++j)
    hermite(positions_(k, j), velocities_(k, j), positions_(k + 1, j), velocities_(k + 1, j), h, s, joints.position[j],
            joints.velocity[j]);
}

void Performance::sampleStrings(double t, std::vector<StringState>& strings) const {
  int k;
  double s;
  locate(times_, t, k, s);
  const double h = times_[k + 1] - times_[k];
  const std::vector<StringState>& a = string_points_[k].strings;
  const std::vector<StringState>& b = string_points_[k + 1].strings;
  strings.resize(a.size());
  for (size_t i = 0; i < a.size(); ++i) {
    StringState& out = strings[i];
    out.name = a[i].name;
    hermite(a[i].control_point.x, a[i].control_point_velocity.x, b[i].control_point.x, b[i].control_point_velocity.x, h,
            s, out.control_point.x, out.control_point_velocity.x);
    hermite(a[i].control_point.y, a[i].control_point_velocity.y, b[i].control_point.y, b[i].control_point_velocity.y, h,
            s, out.control_point.y, out.control_point_velocity.y);
    hermite(a[i].control_point.z, a[i].control_point_velocity.z, b[i].control_point.z, b[i].control_point_velocity.z, h,
            s, out.control_point.z, out.control_point_velocity.z);
    hermite(a[i].length, a[i].length_rate, b[i].length, b[i].length_rate, h, s, out.length, out.length_rate);
    out.control_point_acceleration.x = lerp(a[i].control_point_acceleration.x, b[i].control_point_acceleration.x, s);
    out.control_point_acceleration.y = lerp(a[i].control_point_acceleration.y, b[i].control_point_acceleration.y, s);
    out.control_point_acceleration.z = lerp(a[i].control_point_acceleration.z, b[i].control_point_acceleration.z, s);
    out.length_acceleration = lerp(a[i].length_acceleration, b[i].length_acceleration, s);
    out.tension = lerp(a[i].tension, b[i].tension, s);
    out.min_tension = a[i].min_tension;
    out.tension_margin = out.tension - out.min_tension;
    out.hook = lerp(a[i].hook, b[i].hook, s);
  }
}

void Performance::sampleSkeleton(double t, std::vector<geometry_msgs::Point>& points) const {
  points.clear();
  if (!hasSkeleton()) return;
  int k;
  double s;
  locate(skeleton_.times, t, k, s);
  const std::vector<Vector3>& a = skeleton_.frames[k];
  const std::vector<Vector3>& b = skeleton_.frames[k + 1];
  for (size_t i = 0; i < a.size(); ++i) {
    const Vector3 p = a[i] + s * (b[i] - a[i]);
    geometry_msgs::Point m;
    m.x = p.x();
    m.y = p.y();
    m.z = p.z();
    points.push_back(m);
  }
}

}  // namespace marionette_morph
