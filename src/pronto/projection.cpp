#include "marionette_morph/pronto/projection.hpp"

#include <algorithm>
#include <limits>

namespace marionette_morph {

namespace {
/// The cost (and, with 2 integrands, its constraint part) at (t, x, u), with the tensions
/// of the dynamics solve `data` made there.
void integrandsWithTensions(Cost& cost, double t, const Vector& x, const Vector& u, const ModelData& data, int size,
                            Vector& integrand) {
  integrand.resize(size);
  double constraint_part = 0.0;
  integrand[0] = cost.running(t, x, u, data.tension, size > 1 ? &constraint_part : nullptr);
  if (size > 1) integrand[1] = constraint_part;
}

class ClosedLoop : public OdeSystem {
 public:
  ClosedLoop(const MorphProblem& problem, const Curve& curve, const FeedbackGain* gain)
      : u_out_(problem.model->numInput()), model_(*problem.model), curve_(curve), gain_(gain), cost_(problem.makeCost()), data_(model_) {
    alpha_.resize(model_.numState());
    mu_.resize(model_.numInput());
  }
  int dimension() const override { return model_.numState(); }
  void inputAt(double t, const Vector& x) {
    if (t != cached_time_) {  // the curve and gain at t (rhs and quadrature share them)
      curve_.evaluate(t, alpha_, mu_);
      if (gain_) gain_->evaluate(t, k_);
      cached_time_ = t;
    }
    u_ = mu_;
    if (gain_) {
      error_ = alpha_ - x;
      u_.noalias() += k_ * error_;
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
  // The cost, and apart the constraints' barrier part if there is one.
  int quadratureDimension() const override { return cost_.hasConstraintTerms() ? 2 : 1; }
  bool quadrature(double t, const Vector& x, Vector& integrand) override {
    inputAt(t, x);
    integrand.resize(quadratureDimension());
    if (integrand.size() == 1) integrand[0] = cost_.running(t, x, u_);
    else integrand[0] = cost_.running(t, x, u_, integrand[1]);
    return true;
  }
  // A cost that reads the tensions takes them from the right-hand side's dynamics solve
  // (the integrands ride in the state): as a quadrature, each step's integrand costs a
  // dynamics solve of its own.
  bool quadratureWithRhs() const override { return cost_.dependsOnTensions(); }
  bool rhsWithQuadrature(double t, const Vector& x, Vector& xdot, Vector& integrand) override {
    if (!rhs(t, x, xdot)) return false;
    integrandsWithTensions(cost_, t, x, u_, data_, quadratureDimension(), integrand);
    return true;
  }
  bool hasProjection() const override { return model_.numStrings() > 0; }
  bool project(double, Vector& x) override { return projectOntoConstraints(model_, x); }
  // u = mu + K (alpha - x) and its rate u' = mu' + K' (alpha - x) + K (alpha' - x'),
  // recorded at every reported time; x' from the record (else from the dynamics).
  void onStep(double t, const Vector& x, bool) override { recordInput(t, x, nullptr); }
  void onRecordedStep(double t, const Vector& x, const Eigen::Ref<const Vector>& xdot, bool) override {
    recordInput(t, x, &xdot);
  }
  void recordInput(double t, const Vector& x, const Eigen::Ref<const Vector>* xdot) {
    cached_time_ = std::numeric_limits<double>::quiet_NaN();
    curve_.evaluate(t, alpha_, mu_, alpha_dot_, mu_dot_);
    u_ = mu_;
    u_dot_ = mu_dot_;
    if (gain_) {
      gain_->evaluate(t, k_, k_dot_);
      error_ = alpha_ - x;
      u_.noalias() += k_ * error_;
      if (xdot) {
        error_dot_ = alpha_dot_ - *xdot;
      } else {
        computeDynamics(model_, data_, x, u_);
        error_dot_ = alpha_dot_ - data_.xdot;
      }
      u_dot_.noalias() += k_dot_ * error_;
      u_dot_.noalias() += k_ * error_dot_;
    }
    u_out_.append(t, u_, u_dot_);
  }
  Cost& cost() { return cost_; }
  DenseTrajectory u_out_;

 private:
  const Model& model_;
  const Curve& curve_;
  const FeedbackGain* gain_;
  Cost cost_;
  ModelData data_;
  Vector alpha_, mu_, u_, alpha_dot_, mu_dot_, u_dot_, error_, error_dot_;
  Matrix k_, k_dot_;
  double cached_time_ = std::numeric_limits<double>::quiet_NaN();
};
/// x' = f(x, u) with u linear between grid samples chosen by sampled feedback.
class SampledTracking : public OdeSystem {
 public:
  SampledTracking(const MorphProblem& problem, const TrajectoryPair& target, const FeedbackGain& gain)
      : u_out(problem.model->numInput(), DenseTrajectory::Interpolation::kLinear), problem_(problem), model_(*problem.model), target_(target), gain_(gain),
        cost_(problem.makeCost()), data_(model_) {}
  int dimension() const override { return model_.numState(); }
  double fraction(double t) const { return std::clamp((t - t_k_) / (t_next_ - t_k_), 0.0, 1.0); }
  bool rhs(double t, const Vector& x, Vector& xdot) override {
    const double s = fraction(t);
    u_ = (1.0 - s) * u_k_ + s * u_next_;
    computeDynamics(model_, data_, x, u_);
    xdot = data_.xdot;
    return true;
  }
  bool hasJacobian() const override { return true; }
  bool jacobian(double t, const Vector& x, Eigen::Ref<Matrix> jac) override {
    const double s = fraction(t);
    computeDynamicsDerivatives(model_, data_, x, (1.0 - s) * u_k_ + s * u_next_);
    jac = data_.A;
    return true;
  }
  int quadratureDimension() const override { return cost_.hasConstraintTerms() ? 2 : 1; }
  bool quadrature(double t, const Vector& x, Vector& integrand) override {
    const double s = fraction(t);
    integrand.resize(quadratureDimension());
    u_ = (1.0 - s) * u_k_ + s * u_next_;
    if (integrand.size() == 1) integrand[0] = cost_.running(t, x, u_);
    else integrand[0] = cost_.running(t, x, u_, integrand[1]);
    return true;
  }
  // As ClosedLoop: a cost that reads the tensions takes the dynamics solve's.
  bool quadratureWithRhs() const override { return cost_.dependsOnTensions(); }
  bool rhsWithQuadrature(double t, const Vector& x, Vector& xdot, Vector& integrand) override {
    if (!rhs(t, x, xdot)) return false;  // u_ and data_ at (t, x)
    integrandsWithTensions(cost_, t, x, u_, data_, quadratureDimension(), integrand);
    return true;
  }
  bool hasProjection() const override { return model_.numStrings() > 0; }
  bool project(double, Vector& x) override { return projectOntoConstraints(model_, x); }
  void onStep(double t, const Vector& x, bool on_grid) override {
    if (on_grid) {
      const std::vector<double>& grid = problem_.grid;
      const size_t k = std::lower_bound(grid.begin(), grid.end(), t - 1e-12) - grid.begin();
      if (k == 0) u_next_ = target_.u(t);
      u_k_ = u_next_;
      t_k_ = t;
      if (k + 1 < grid.size()) {
        t_next_ = grid[k + 1];
        gain_.evaluate(t_next_, k_);
        u_next_ = target_.u(t_next_) + k_ * (target_.x(t) - x);
      } else {
        t_next_ = t + 1.0;
        u_next_ = u_k_;
      }
    }
    u_out.append(t, (1.0 - fraction(t)) * u_k_ + fraction(t) * u_next_, (u_next_ - u_k_) / (t_next_ - t_k_));
  }
  Cost& cost() { return cost_; }
  DenseTrajectory u_out;

 private:
  const MorphProblem& problem_;
  const Model& model_;
  const TrajectoryPair& target_;
  const FeedbackGain& gain_;
  Cost cost_;
  ModelData data_;
  Vector u_k_, u_next_, u_;
  double t_k_ = 0.0, t_next_ = 1.0;
  Matrix k_;
};
}  // namespace

ProjectionOutcome projectOntoSampledInputs(const MorphProblem& problem, const TrajectoryPair& target,
                                           const FeedbackGain& gain, const SolverOptions& options,
                                           CvodesIntegrator& integrator, const std::atomic<bool>* cancel) {
  ProjectionOutcome out;
  SampledTracking system(problem, target, gain);
  IntegratorSettings settings = options.output_integration;
  settings.steps_end_on_grid = true;  // the inputs' slope changes at every sample
  const IntegrationOutcome run = integrator.integrate(system, problem.start_time, problem.end_time, problem.initial_state,
                                                      problem.grid, settings, &out.trajectory.x, cancel);
  out.ok = run.ok();
  out.cancelled = run.status == IntegrationStatus::kCancelled;
  if (!out.ok) {
    out.message = "sampled-input projection: " + run.message;
    if (settings.explicit_runge_kutta && !out.cancelled)
      out.message += " (with explicit Runge-Kutta steps: for a stiff model, set the optimizer option "
                     "output_integration: {explicit_runge_kutta: false})";
    return out;
  }
  out.trajectory.u = std::move(system.u_out);
  out.cost = run.quadrature[0] + system.cost().terminal(run.final_state);
  if (run.quadrature.size() > 1) out.constraint_cost = run.quadrature[1];
  return out;
}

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
  if (run.quadrature.size() > 1) out.constraint_cost = run.quadrature[1];
  if (!std::isfinite(out.cost)) {
    out.ok = false;
    out.message = "projection: the cost is not finite";
  }
  return out;
}

ProjectionOutcome projectStringTracking(const MorphProblem& problem, double bandwidth, const SolverOptions& options,
                                        CvodesIntegrator& integrator, const std::atomic<bool>* cancel) {
  const Model& model = *problem.model;
  const int nq = model.numConfiguration(), nd = model.numDynamic(), nx = model.numState(), nu = model.numInput();
  // The desired curve at the grid times: x_d' = (q_d', q_d'') exactly, u_d' (u_d is
  // piecewise linear: the second derivative of a cubic spline) by central differences.
  TrajectoryPair desired{DenseTrajectory(nx), DenseTrajectory(nu)};
  Vector xd(nx), ud(nu), xd_rate(nx), qdd(nq), x_side(nx), u_before(nu), u_after(nu);
  const double h = 1e-6 * std::max(problem.end_time - problem.start_time, 1.0);
  for (const double t : problem.grid) {
    problem.desired->evaluate(t, xd, ud);
    problem.desired->evaluateAcceleration(t, qdd);
    xd_rate << xd.tail(nq), qdd;
    const double before = std::max(problem.start_time, t - h), after = std::min(problem.end_time, t + h);
    problem.desired->evaluate(before, x_side, u_before);
    problem.desired->evaluate(after, x_side, u_after);
    desired.x.append(t, xd, xd_rate);
    desired.u.append(t, ud, (u_after - u_before) / (after - before));
  }
  // K: w^2 on each kinematic variable's position error, 2 w on its velocity error.
  Matrix gain = Matrix::Zero(nu, nx);
  for (int i = 0; i < nu; ++i) {
    gain(i, nd + i) = bandwidth * bandwidth;
    gain(i, nq + nd + i) = 2.0 * bandwidth;
  }
  Matrix packed(nu * nx, 2);
  packed.col(0) = Eigen::Map<const Vector>(gain.data(), nu * nx);
  packed.col(1) = packed.col(0);
  const FeedbackGain feedback(nu, nx, CubicSpline({problem.start_time, problem.end_time}, packed));
  const Curve curve{&desired.x, &desired.u};
  ProjectionOutcome out = project(problem, curve, nu > 0 ? &feedback : nullptr, options, integrator, cancel);
  if (!out.ok && !out.cancelled) out.message = "string tracking " + out.message;
  return out;
}

}  // namespace marionette_morph
