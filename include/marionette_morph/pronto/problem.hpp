// The trajectory-morphing optimal control problem and the trajectories the
// optimizer passes around. ROS-free.
//
//   h(x, u) = integral_t0^T l(t, x, u) dt + m(x(T))
// with l and m sums of named cost terms (cost.hpp; the paper's problem: the weighted
// quadratic tracking (x - xd)' Q (x - xd) + (u - ud)' R (u - ud) and
// (x(T) - xd(T))' P1 (x(T) - xd(T))), over trajectories with x' = f(x, u), x(t0) fixed.
#pragma once

#include <memory>
#include <vector>

#include "marionette_morph/core/cubic_spline.hpp"
#include "marionette_morph/core/model.hpp"
#include "marionette_morph/integration/dense_trajectory.hpp"
#include "marionette_morph/mapping/desired_trajectory.hpp"
#include "marionette_morph/pronto/constraints.hpp"
#include "marionette_morph/pronto/cost.hpp"

namespace marionette_morph {

/// Diagonal weights in state and input order: of the joint tracking terms in a
/// configuration, and the regulator's (the projection operator's) base weights.
struct CostWeights {
  Vector state;     ///< Q diagonal (nx)
  Vector input;     ///< R diagonal (nu)
  Vector terminal;  ///< P1 diagonal (nx)
};

struct MorphProblem {
  std::shared_ptr<const Model> model;
  std::shared_ptr<const DesiredTrajectory> desired;
  std::shared_ptr<const CostModel> cost;
  /// Taut strings and rig limits (null or empty: none; the solver keeps them by a
  /// barrier: SolverOptions::barrier_*).
  std::shared_ptr<const ConstraintSet> constraints;
  /// Base weights of the regulator Riccati (Qr, Rr, Pr before SolverOptions'
  /// regulator scales): they define the projection operator, not the optimum. Rr > 0.
  CostWeights regulator;
  double start_time = 0.0, end_time = 0.0;
  Vector initial_state;        ///< x(t0), on the constraint manifold
  std::vector<double> grid;    ///< knot grid (s): every integration step ends on it; the output samples

  /// Checks sizes and finiteness; throws MorphError naming the field.
  void validate() const;
  /// The cost evaluator of this problem (one per thread).
  Cost makeCost() const { return Cost(*model, cost, *desired, end_time); }
};

/// An admissible (or candidate) trajectory: states and inputs with their time
/// derivatives on the integrator's steps (cubic Hermite), so fast transients keep
/// their resolution and (x, u) stay consistent between knots.
struct TrajectoryPair {
  DenseTrajectory x;
  DenseTrajectory u;
};

/// The curve xi = (x + gamma z, u + gamma v) that a trial projects (z, v optional).
struct Curve {
  const DenseTrajectory* x = nullptr;
  const DenseTrajectory* u = nullptr;
  const DenseTrajectory* z = nullptr;
  const DenseTrajectory* v = nullptr;
  double gamma = 0.0;
  void evaluate(double t, Vector& alpha, Vector& mu) const;
  /// Also the time derivatives.
  void evaluate(double t, Vector& alpha, Vector& mu, Vector& alpha_dot, Vector& mu_dot) const;
};

/// A trajectory that holds x0 still with inputs u0 over [t0, T] (the initial guess).
TrajectoryPair constantTrajectory(double t0, double t1, const Vector& x0, const Vector& u0);

/// Uniform grid t0, t0 + dt, ..., ending exactly at t1.
std::vector<double> uniformGrid(double t0, double t1, double dt);

}  // namespace marionette_morph
