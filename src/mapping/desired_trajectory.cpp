#include "marionette_morph/mapping/desired_trajectory.hpp"

namespace marionette_morph {

DesiredTrajectory::DesiredTrajectory(const Model& model, std::vector<double> times, const Matrix& configurations)
    : spline_(std::move(times), configurations.transpose()),
      num_configuration_(model.numConfiguration()),
      num_dynamic_(model.numDynamic()) {
  if (configurations.cols() != num_configuration_)
    throw MorphError("DesiredTrajectory: configurations need one column per configuration variable");
}

void DesiredTrajectory::evaluate(double t, Eigen::Ref<Vector> xd, Eigen::Ref<Vector> ud) const {
  spline_.evaluate(t, &q_, &qd_, &qdd_);
  xd.head(num_configuration_) = q_;
  xd.tail(num_configuration_) = qd_;
  ud = qdd_.tail(num_configuration_ - num_dynamic_);
}

void DesiredTrajectory::evaluateAcceleration(double t, Eigen::Ref<Vector> qdd) const {
  spline_.evaluate(t, &q_, &qd_, &qdd_);
  qdd = qdd_;
}

}  // namespace marionette_morph
