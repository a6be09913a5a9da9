// A performance: an admissible trajectory with its string setpoints (and optionally
// the source skeleton) as sampled by the morph server, interpolated at any time.
// Positions: cubic Hermite from the samples' positions and velocities (C1, exact at
// the samples); velocities: that cubic's derivative; accelerations, tensions, hooks
// and skeleton points: linear.
#pragma once

#include <sensor_msgs/JointState.h>
#include <trajectory_msgs/JointTrajectory.h>

#include <optional>
#include <string>
#include <vector>

#include "marionette_morph/SkeletonTrajectory.h"
#include "marionette_morph/StringTrajectory.h"
#include "marionette_morph/core/types.hpp"
#include "marionette_morph/mapping/skeleton.hpp"

namespace marionette_morph {

class Performance {
 public:
  /// Checks that the messages belong together (same stamp and length, consistent
  /// sizes, strictly increasing finite times, finite values); throws MorphError naming
  /// the field. A skeleton with another stamp or fewer than two frames is ignored; one
  /// that matches is checked by readSkeletonMsg.
  Performance(const trajectory_msgs::JointTrajectory& trajectory, const StringTrajectory& strings,
              const SkeletonTrajectory* skeleton = nullptr);

  double duration() const { return times_.back(); }
  const std::string& frameId() const { return frame_id_; }
  const std::vector<std::string>& jointNames() const { return joint_names_; }
  const std::vector<std::string>& stringNames() const { return string_names_; }
  bool hasSkeleton() const { return !skeleton_.times.empty(); }
  const std::vector<std::pair<int, int>>& skeletonSegments() const { return skeleton_.segments; }

  /// t in [0, duration] (clamped): joint positions and velocities into `joints`
  /// (name, position, velocity; header left alone).
  void sampleJoints(double t, sensor_msgs::JointState& joints) const;
  /// Every string's state at t.
  void sampleStrings(double t, std::vector<StringState>& strings) const;
  /// The skeleton's points at t (empty without a skeleton).
  void sampleSkeleton(double t, std::vector<geometry_msgs::Point>& points) const;

 private:
  std::string frame_id_;
  std::vector<std::string> joint_names_, string_names_;
  std::vector<double> times_;               // s from the start, strictly increasing
  Matrix positions_, velocities_;           // samples x joints
  std::vector<StringTrajectoryPoint> string_points_;
  Skeleton skeleton_;  // no frames: none
};

}  // namespace marionette_morph
