// The desired marionette trajectory (x_d(t), u_d(t)) of a morph: a C2 cubic spline
// through mapped configurations, differentiated for the desired velocities and, for
// the kinematic variables, the desired inputs u_d = q_kin''. It ignores dynamics.
#pragma once

#include "marionette_morph/core/model.hpp"
#include "marionette_morph/core/cubic_spline.hpp"

namespace marionette_morph {

class DesiredTrajectory {
 public:
  /// configurations: one row per sample time, one column per configuration variable.
  DesiredTrajectory(const Model& model, std::vector<double> times, const Matrix& configurations);

  double startTime() const { return spline_.startTime(); }
  double endTime() const { return spline_.endTime(); }
  int numState() const { return 2 * num_configuration_; }
  int numInput() const { return num_configuration_ - num_dynamic_; }

  /// x_d(t) = (q_d, q_d') and u_d(t) = q_d,kin''; t is clamped to the span.
  void evaluate(double t, Eigen::Ref<Vector> xd, Eigen::Ref<Vector> ud) const;
  /// q_d''(t) of every configuration variable (the kinematic part is u_d).
  void evaluateAcceleration(double t, Eigen::Ref<Vector> qdd) const;

 private:
  CubicSpline spline_;
  int num_configuration_, num_dynamic_;
  mutable Vector q_, qd_, qdd_;
};

}  // namespace marionette_morph
