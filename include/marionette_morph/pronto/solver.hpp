// PRONTO, the projection-operator Newton method (Hauser), for trajectory morphing.
//
// solve() starts from an admissible trajectory and repeats:
//   1. linearize along the current iterate and build the regulator gain Kr(t);
//   2. compute a descent direction zeta from the LQ subproblem (steepest descent in
//      the cost's metric for the first iterations, Newton after; Newton falls back
//      to steepest descent when its Riccati escapes or Dh . zeta >= 0);
//   3. stop if |Dh . zeta| <= tolerance * h, the iteration limit is hit, or a cancel
//      was requested;
//   4. Armijo: project x + gamma zeta for gamma = 1, beta, beta^2, ... until
//      h(P(xi)) <= h + alpha gamma Dh . zeta; a failed projection counts as rejected.
// Every iterate is admissible and has lower cost than the one before, so the current
// iterate is always the best one found. With constraints (MorphProblem::constraints:
// taut strings, rig limits) solve() runs such solves in phases of a barrier
// continuation (SolverOptions::barrier_*); each phase has its own objective. The result is that iterate re-projected onto
// inputs linear between the grid samples (projectOntoSampledInputs).
#pragma once

#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "marionette_morph/pronto/options.hpp"
#include "marionette_morph/pronto/problem.hpp"

namespace marionette_morph {

enum class DescentMethod { kSteepest, kNewton };
const char* toString(DescentMethod method);

/// One iteration as reported to callbacks and in the result history. Iteration k
/// reports the cost of iterate k, the descent derivative of its direction, the method
/// that found it and the accepted Armijo step (0 if none was taken).
struct IterationReport {
  int iteration = 0;
  double cost = 0.0;
  double descent = 0.0;  ///< Dh . zeta
  DescentMethod method = DescentMethod::kSteepest;
  double step = 0.0;
  int line_search_trials = 0;
  /// Relative tolerance the accepted trial was integrated at (0 if none was accepted):
  /// looser while the promised decrease is large (SolverOptions::trial_tolerance_factor).
  double trial_tolerance = 0.0;
  double elapsed_s = 0.0;  ///< since solve() started
  /// The constraints' barrier weight eps of the phase this iteration belongs to (0: the
  /// unconstrained phase, or no constraints; SolverOptions::barrier_*).
  double barrier_weight = 0.0;
  /// The phase: 0 the unconstrained one, then the barrier phases 1, 2, ... (each with its
  /// own objective: the cost falls within a phase).
  int barrier_phase = 0;
  std::string note;        ///< why Newton fell back, if it did
  /// The regulator was the previous iteration's (SolverOptions::regulator_reuse_decrease).
  bool regulator_kept = false;
  /// A Newton direction with the previous (Newton) iteration's feedback gain kept: no
  /// costate, Newton terms or Riccati pass this iteration (SolverOptions::newton_gain_reuse_ratio).
  bool newton_gain_kept = false;
  /// The steepest direction with the gain Ko of a steepest Riccati solved since the kept
  /// regulator was built: only its affine term solved (SolverOptions::steepest_gain_reuse).
  bool steepest_gain_kept = false;
  /// The regularization mu of a fresh Newton direction (0: pure Newton;
  /// SolverOptions::newton_regularization_retries).
  double newton_regularization = 0.0;
  /// The Newton direction came from the convexified model (SolverOptions::newton_convexify).
  bool newton_convexified = false;
  /// Knot spacing (s) of the linearization this iteration used: far_linearization_spacing
  /// while far from the optimum, else linearization_spacing (SolverOptions).
  double linearization_spacing = 0.0;
  // Wall time of this iteration's parts (s).
  double linearization_s = 0.0;  ///< the linearization table along the iterate
  double regulator_s = 0.0;    ///< regulator Riccati (and, beside it, a steepest direction)
  double direction_s = 0.0;    ///< costate, Newton terms, descent Riccati, direction
  double line_search_s = 0.0;  ///< Armijo trials (projections)
};

/// kConstraintsViolated: converged as far as the barrier allows, but some constraint
/// (a string's min_tension, a rig limit) is not met somewhere; the message says which
/// and when, and the trajectory is the best admissible one.
enum class SolverStatus {
  kConverged,
  kIterationLimit,
  kLineSearchFailed,
  kCancelled,
  kFailed,
  kTimeLimit,
  kConstraintsViolated
};
const char* toString(SolverStatus status);

struct SolverResult {
  SolverStatus status = SolverStatus::kFailed;
  std::string message;
  /// The best admissible trajectory found, re-projected so that its inputs are linear
  /// between the grid samples (how results are reported and replayed); after a cancel,
  /// for promptness, the iterate itself (admissible with continuous inputs).
  TrajectoryPair trajectory;
  /// The tracking cost of `trajectory` (the cost terms by their weights; what the
  /// benchmarks compare), without the constraints' barrier.
  double cost = 0.0;
  double continuous_cost = 0.0;  ///< the same of the optimizer's own (continuous-input) iterate
  /// With constraints (MorphProblem::constraints): the barrier's part of the objective
  /// the last phase minimized at `trajectory` (objective = cost + constraint_cost), the
  /// barrier's final weight eps and relaxation delta, how many barrier phases ran (0:
  /// the unconstrained optimum met the constraints), and how `trajectory` meets them.
  double constraint_cost = 0.0;
  double barrier_weight = 0.0, barrier_relaxation = 0.0;
  int barrier_phases = 0;
  ConstraintReport constraint_report;
  double objective() const { return cost + constraint_cost; }
  int iterations = 0;          ///< accepted steps
  /// The first iterate's origin: "given" (solve's curve) or "string_tracking"
  /// (SolverOptions::initial_guess; a string tracking that cannot be simulated, or whose
  /// solve ends failed or with a failed line search, falls back to "given").
  std::string initial_guess;
  /// Why the options' string tracking did not start the solve ("" if it did, or was not
  /// asked for); also at the end of `message`.
  std::string initial_guess_failure;
  std::vector<IterationReport> history;
  double wall_time_s = 0.0;
  bool converged() const { return status == SolverStatus::kConverged; }
};

using IterationCallback = std::function<void(const IterationReport&)>;

class ProntoSolver {
 public:
  ProntoSolver(const MorphProblem& problem, SolverOptions options);

  /// Optimizes from `initial`, which is projected open loop first (so any curve
  /// starting at the problem's initial state may be given), unless the options ask for
  /// string tracking (SolverOptions::initial_guess), `initial` then being the fall-back. `cancel`, when set, stops
  /// within one integration step; the result then carries the best iterate.
  SolverResult solve(const TrajectoryPair& initial, const IterationCallback& callback = nullptr,
                     const std::atomic<bool>* cancel = nullptr);

  const SolverOptions& options() const { return options_; }

 private:
  SolverResult solveConstrained(const TrajectoryPair& initial, const IterationCallback& callback,
                                const std::atomic<bool>* cancel) const;
  const MorphProblem& problem_;
  SolverOptions options_;
};

}  // namespace marionette_morph
