// The ODE interface the optimizer sees, and its SUNDIALS implementation: CVODES (BDF
// with a dense direct linear solver, or Adams), or ARKODE's explicit Runge-Kutta for
// non-stiff systems whose law changes at the grid times. ROS-free.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "marionette_morph/integration/dense_trajectory.hpp"

namespace marionette_morph {

/// y' = g(t, y), optionally with a Jacobian, quadratures (integrals of a function of
/// the solution, error-controlled with the solution's tolerances) and a projection
/// onto an invariant manifold.
class OdeSystem {
 public:
  virtual ~OdeSystem() = default;
  virtual int dimension() const = 0;
  /// Returns false for a failure the integrator may retry with a smaller step.
  virtual bool rhs(double t, const Vector& y, Vector& ydot) = 0;
  virtual bool hasJacobian() const { return false; }
  virtual bool jacobian(double /*t*/, const Vector& /*y*/, Eigen::Ref<Matrix> /*jac*/) { return false; }
  virtual int quadratureDimension() const { return 0; }
  virtual bool quadrature(double /*t*/, const Vector& /*y*/, Vector& /*integrand*/) { return false; }
  /// Integrands that share the right-hand side's work (a dynamics solve): with
  /// IntegratorSettings::quadrature_with_rhs (BDF with the dense solver, or explicit
  /// Runge-Kutta) they are integrated as extra state components, evaluated by
  /// rhsWithQuadrature at every right-hand side (the Newton iterations see them with no
  /// Jacobian rows: nothing depends on them), instead of by quadrature() once per step
  /// at a point where the right-hand side was not evaluated. Error-controlled alike.
  virtual bool quadratureWithRhs() const { return false; }
  virtual bool rhsWithQuadrature(double /*t*/, const Vector& /*y*/, Vector& /*ydot*/, Vector& /*integrand*/) {
    return false;
  }
  /// A Newton solver of its own (IntegratorSettings::structured_newton): BDF's Newton
  /// systems (I - gamma J) x = b solved by the system with its Jacobian's structure
  /// (a Riccati equation: Bartels-Stewart on its Lyapunov operator) instead of a dense
  /// LU of J. The integrator calls setupNewton at the predicted (t, y) when the last
  /// setup is stale (20 steps old, or a Newton iteration failed to converge since), and
  /// solveNewton with the current gamma.
  virtual bool hasNewtonSolver() const { return false; }
  virtual bool setupNewton(double /*t*/, const Vector& /*y*/) { return false; }
  /// b -> (I - gamma J)^-1 b with the Jacobian of the last setupNewton; false if singular.
  virtual bool solveNewton(double /*gamma*/, Vector& /*b*/) { return false; }
  virtual bool hasProjection() const { return false; }
  /// Moves y onto the manifold in place; false if it cannot.
  virtual bool project(double /*t*/, Vector& /*y*/) { return true; }
  /// Called at every accepted step or only at the grid times (see IntegratorSettings),
  /// and at the initial time, with the solution there;
  /// `on_grid` tells whether t is one of the grid times (every grid time is reported,
  /// as a step end or interpolated).
  virtual void onStep(double /*t*/, const Vector& /*y*/, bool /*on_grid*/) {}
  /// Called instead of onStep where the integration keeps a record (after the initial
  /// time, which onStep reports), with the record's derivative at t (from the
  /// integrator's interpolant: y' to the integration's accuracy, not re-evaluated at a
  /// projected y). By default, onStep.
  virtual void onRecordedStep(double t, const Vector& y, const Eigen::Ref<const Vector>& /*ydot*/, bool on_grid) {
    onStep(t, y, on_grid);
  }
};

struct IntegratorSettings {
  double relative_tolerance = 1e-8;
  double absolute_tolerance = 1e-10;
  double max_step = 0.01;        ///< s, the longest step
  /// Step budget per second of the interval (the grid's stops come on top): more
  /// steps is a failed integration, so a runaway trial ends in bounded time.
  double max_steps_per_second = 20000;
  double blow_up_bound = 1e8;    ///< |y|_inf above this counts as a failed integration
  /// true: BDF with a dense direct linear solver (and the system's Jacobian and
  /// projection); false: Adams with fixed-point iteration (no linear algebra; for
  /// mildly stiff systems whose dimension makes dense LU factorizations costly).
  bool stiff = true;
  /// true: every step ends on a grid time (for right-hand sides that change law
  /// there); false: steps are as long as accuracy allows and the grid values come
  /// from the integrator's interpolant (projected onto the manifold, if any).
  bool steps_end_on_grid = false;
  /// true: onStep and the record see every step and every grid time; false: only the
  /// grid times (trajectories stored at the grid's resolution).
  bool report_every_step = true;
  /// > 0: at most this many steps instead of the per-second budget (an absolute budget,
  /// e.g. relative to another integration's step count).
  long max_steps = 0;
  /// < 1: the step budget is spent in proportion to the interval covered: by time t at
  /// most budget * (floor + (1 - floor) * |t - t0| / |t1 - t0|) steps. A solution that
  /// stiffens early (a Riccati on its way to a conjugate point) then fails early.
  double prorated_budget_floor = 1.0;
  /// true (overrides `stiff`): ARKODE's explicit Runge-Kutta (Cash-Karp 5(4)), for
  /// non-stiff systems whose right-hand side changes law at the grid times
  /// (`steps_end_on_grid`): a one-step method restarts there at no cost, where a BDF
  /// history spans every change. The projection, if any, is applied at the grid times
  /// (with steps ending there; else at every step end), the integration restarting from it.
  bool explicit_runge_kutta = false;
  /// > 0, with grid storage (report_every_step false; BDF/Adams only): the step ends
  /// inside a grid interval are recorded (and shown to onStep) as well when the cubic
  /// Hermite through the interval's two grid knots misses one of them by more than this
  /// multiple of the integration tolerance (weighted RMS over the components, as in the
  /// error test). The record then carries the solution to about that accuracy where the
  /// grid alone cannot (fast features); smooth stretches stay at the grid. 0: off.
  double record_refinement = 0.0;
  /// With `stiff`: the Newton systems are solved by the system's own solver where it has
  /// one (OdeSystem::hasNewtonSolver), a dense LU otherwise.
  bool structured_newton = false;
  /// Quadratures the system computes with its right-hand side (OdeSystem::quadratureWithRhs)
  /// ride in the state (BDF with the dense solver, explicit Runge-Kutta): they save the
  /// work the two share (a dynamics solve), at more integrand evaluations (one per
  /// right-hand side, not per step); they pay where that work dominates the integrand.
  bool quadrature_with_rhs = false;
};

enum class IntegrationStatus { kSuccess, kFailed, kCancelled };

struct IntegrationOutcome {
  IntegrationStatus status = IntegrationStatus::kSuccess;
  std::string message;           ///< why it failed
  double time_reached = 0.0;
  long steps = 0, rhs_evaluations = 0;
  Vector final_state;            ///< y(t1) (or where it stopped)
  Vector quadrature;             ///< integrals over [t0, t1] (sign: as integrated in time)
  bool ok() const { return status == IntegrationStatus::kSuccess; }
};

/// Integrates from t0 to t1 (backward if t1 < t0). The grid times between them
/// (ascending list, may be empty) are reported to onStep and stored as knots.
/// If `record` is given it receives (t, y, y') at every step, in increasing time.
/// A set `cancel` flag stops the integration at the next step.
/// (Despite the name, the method is the settings' choice: CVODES BDF or Adams, or ARKODE ERK.)
class CvodesIntegrator {
 public:
  CvodesIntegrator();
  ~CvodesIntegrator();
  CvodesIntegrator(const CvodesIntegrator&) = delete;
  CvodesIntegrator& operator=(const CvodesIntegrator&) = delete;

  IntegrationOutcome integrate(OdeSystem& system, double t0, double t1, const Vector& y0,
                               const std::vector<double>& grid, const IntegratorSettings& settings,
                               DenseTrajectory* record = nullptr,
                               const std::atomic<bool>* cancel = nullptr);

  /// A time after which every integration stops at its next step as if cancelled
  /// (status kCancelled, message "deadline"): a wall-time budget over many integrations.
  /// The default, time_point::max(), never comes.
  void setDeadline(std::chrono::steady_clock::time_point deadline) { deadline_ = deadline; }
  bool pastDeadline() const {
    return deadline_ != std::chrono::steady_clock::time_point::max() && std::chrono::steady_clock::now() >= deadline_;
  }

  struct Impl;  // SUNDIALS state (defined in the source file)

 private:
  IntegrationOutcome integrateExplicit(OdeSystem& system, double t0, double t1, const Vector& y0,
                                       const std::vector<double>& grid, const IntegratorSettings& settings,
                                       DenseTrajectory* record, const std::atomic<bool>* cancel);
  /// The cancel flag is set or the deadline has passed.
  bool stopRequested(const std::atomic<bool>* cancel) const {
    return (cancel && cancel->load(std::memory_order_relaxed)) || pastDeadline();
  }
  std::unique_ptr<Impl> impl_;
  std::chrono::steady_clock::time_point deadline_ = std::chrono::steady_clock::time_point::max();
};

}  // namespace marionette_morph
