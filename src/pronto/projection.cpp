#include "marionette_morph/pronto/projection.hpp"

namespace marionette_morph {

namespace {
class ClosedLoop : public OdeSystem {
 public:
  ClosedLoop(const MorphProblem& problem, const Curve& curve, const FeedbackGain* gain)
      : u_out_(problem.model->numInput()), model_(*problem.model), curve_(curve), gain_(gain), cost_(problem), data_(model_) {
    alpha_.resize(model_.numState());
    mu_.resize(model_.numInput());
  }
  int dimension() const override { return model_.numState(); }
  void inputAt(double t, const Vector& x) {
    curve_.evaluate(t, alpha_, mu_);
    u_ = mu_;
    if (gain_) {
      gain_->evaluate(t, k_);
      u_.noalias() += k_ * (alpha_ - x);
    }
  }
  bool rhs(double t, const Vector& x, Vector& xdot) override {
    inputAt(t, x);
    computeDynamics(model_, data_, x, u_);
    xdot = data_.xdot;
    return true;
  }
  bool hasJacobian() const override { return true; }
  bool jacobian(double t, const Vector& x, Eigen::Ref<Matrix> jac) override {
    inputAt(t, x);
    computeDynamicsDerivatives(model_, data_, x, u_);
    jac = data_.A;
    if (gain_) jac.noalias() -= data_.B * k_;
    return true;
  }
  int quadratureDimension() const override { return 1; }
  bool quadrature(double t, const Vector& x, Vector& integrand) override {
    inputAt(t, x);
    integrand.resize(1);
    integrand[0] = cost_.running(t, x, u_);
    return true;
  }
  bool hasProjection() const override { return model_.numStrings() > 0; }
  bool project(double, Vector& x) override { return projectOntoConstraints(model_, x); }
  // u = mu + K (alpha - x) and its rate, recorded at every step.
  void onStep(double t, const Vector& x, bool) override {
    curve_.evaluate(t, alpha_, mu_, alpha_dot_, mu_dot_);
    u_ = mu_;
    u_dot_ = mu_dot_;
    if (gain_) gain_->evaluate(t, k_, k_dot_);
    if (gain_) u_.noalias() += k_ * (alpha_ - x);
    computeDynamics(model_, data_, x, u_);
    if (gain_) u_dot_.noalias() += k_dot_ * (alpha_ - x) + k_ * (alpha_dot_ - data_.xdot);
    u_out_.append(t, u_, u_dot_);
  }
  const TrackingCost& cost() const { return cost_; }
  DenseTrajectory u_out_;

 private:
  const Model& model_;
  const Curve& curve_;
  const FeedbackGain* gain_;
  TrackingCost cost_;
  ModelData data_;
  Vector alpha_, mu_, u_, alpha_dot_, mu_dot_, u_dot_;
  Matrix k_, k_dot_;
};
}  // namespace

ProjectionOutcome project(const MorphProblem& problem, const Curve& curve, const FeedbackGain* gain,
                          const SolverOptions& options, CvodesIntegrator& integrator, const std::atomic<bool>* cancel) {
  ProjectionOutcome out;
  ClosedLoop system(problem, curve, gain);
  Vector x0 = problem.initial_state;
  const IntegrationOutcome run = integrator.integrate(system, problem.start_time, problem.end_time, x0, problem.grid,
                                                      options.state_integration, &out.trajectory.x, cancel);
  out.ok = run.ok();
  out.cancelled = run.status == IntegrationStatus::kCancelled;
  if (!out.ok) {
    out.message = "projection: " + run.message;
    return out;
  }
  out.trajectory.u = std::move(system.u_out_);
  out.cost = run.quadrature[0] + system.cost().terminal(run.final_state);
  if (!std::isfinite(out.cost)) {
    out.ok = false;
    out.message = "projection: the cost is not finite";
  }
  return out;
}

}  // namespace marionette_morph
