// The projection operator P(xi): from a curve xi = (alpha, mu) (not necessarily
// admissible) to the admissible trajectory
//   x(t0) = alpha(t0),  x' = f(x, u),  u = mu + K(t) (alpha - x),
// integrated with CVODES (BDF) and kept on the string constraint manifold by
// CVODES' projection after every step. Also returns the cost h of the result.
#pragma once

#include <atomic>

#include "marionette_morph/integration/ode.hpp"
#include "marionette_morph/pronto/lq_solvers.hpp"
#include "marionette_morph/pronto/options.hpp"
#include "marionette_morph/pronto/problem.hpp"

namespace marionette_morph {

struct ProjectionOutcome {
  bool ok = false;
  bool cancelled = false;
  std::string message;  ///< why the projection failed (blow-up, integrator failure, ...)
  double cost = 0.0;
  /// The constraints' barrier part of `cost` (0 without constraint terms).
  double constraint_cost = 0.0;
  TrajectoryPair trajectory;
};

/// Projects `curve` with the feedback `gain` (nullptr: open loop, u = mu).
ProjectionOutcome project(const MorphProblem& problem, const Curve& curve, const FeedbackGain* gain,
                          const SolverOptions& options, CvodesIntegrator& integrator,
                          const std::atomic<bool>* cancel);

/// The marionette whose strings play the map's string motion: from the problem's
/// initial state, u = u_d + w^2 (q_kin,d - q_kin) + 2 w (q_kin,d' - q_kin') with
/// w = `bandwidth` (rad/s) on each kinematic variable (string control points and
/// lengths, m), the joints driven only by the strings (no feedback on them). An
/// admissible trajectory (SolverOptions::initial_guess "string_tracking"); the desired
/// trajectory enters through its values at the grid times (cubic Hermite between them).
ProjectionOutcome projectStringTracking(const MorphProblem& problem, double bandwidth, const SolverOptions& options,
                                        CvodesIntegrator& integrator, const std::atomic<bool>* cancel = nullptr);

/// The admissible trajectory whose inputs are linear between the grid samples (as the
/// results are reported), tracking `target` with sampled feedback: on [t_k, t_k+1] u
/// runs linearly from u_k to u_k+1 = u*(t_k+1) + K(t_k+1) (x*(t_k) - x(t_k)). The
/// feedback acts one sample late: the closed loop must be slow against the sample rate
/// (see SolverOptions::output_regulator_*).
ProjectionOutcome projectOntoSampledInputs(const MorphProblem& problem, const TrajectoryPair& target,
                                           const FeedbackGain& gain, const SolverOptions& options,
                                           CvodesIntegrator& integrator, const std::atomic<bool>* cancel = nullptr);

}  // namespace marionette_morph
