// Settings of the projection-operator Newton method. Every field has a default that
// works for the shipped problems; any subset can be set from YAML.
#pragma once

#include <string>

#include "marionette_morph/integration/ode.hpp"

namespace YAML { class Node; }

namespace marionette_morph {

/// SolverOptions::linearization_spacing's default (s), also LocalModel's.
inline constexpr double kDefaultLinearizationSpacing = 0.01;

struct SolverOptions {
  int max_iterations = 50;
  /// A budget of wall-clock time for the solve (s; 0: none). When it runs out the solve
  /// stops at the next integrator step and returns the best admissible iterate so far
  /// (status time_limit; its inputs the optimizer's continuous ones, not resampled,
  /// since resampling would take more time).
  double max_wall_time = 0.0;
  /// The first iterate: "given" projects the curve handed to solve() open loop (the
  /// callers hand it the marionette held still at its initial state with zero inputs,
  /// as both benchmark problems pin it). "string_tracking" starts from the marionette
  /// whose strings play the map's string motion while its joints swing freely
  /// (projectStringTracking, string_tracking_bandwidth): the desired inputs with a
  /// critically damped feedback that brings the kinematic variables onto the desired
  /// ones from any initial state. If that simulation fails (blows up), or the solve from
  /// it ends failed or with a failed line search, the given curve is used (the solve
  /// again) and the result's message says why. On the arm it needs fewer iterations
  /// (the robustness sweep: 14 of 17 converging motions 1 to 7 fewer, the 10 s waving
  /// morph 7 against 12; 3 noisy ones 2 to 4 more, the same optima to 3e-5), on the puppet's
  /// windows it is mixed (the 0 to 0.5 s CMU window's first line search fails).
  std::string initial_guess = "given";
  /// rad/s: the natural frequency w of string tracking's feedback on each kinematic
  /// variable, u = u_d + w^2 (q_d - q) + 2 w (q_d' - q') (critically damped, settled
  /// in about 6 / w s). 3 and 10 gave the arm's sweep the same iterations.
  double string_tracking_bandwidth = 10.0;
  /// Converged when |Dh . zeta| <= tolerance * h (relative to the cost).
  double tolerance = 1e-6;
  /// Iterations (from 0) that use steepest descent before Newton is tried. After
  /// them Newton is tried once the previous iteration took a full step or was Newton.
  int steepest_iterations = 2;
  /// ... and once the last iteration's |Dh.zeta| is below this fraction of the cost
  /// (the steepest model then promises a decrease below 5 %): farther out the Newton
  /// model is seldom positive definite, and a failed attempt costs the costate, the
  /// Newton terms and most of a Riccati pass (the arm at |Dh.zeta| = 1.2 h: 23 ms, 7 % of
  /// the morph; its first Newton success came at 0.06 h; the puppet's windows' first
  /// attempts, which failed, came at 0.18 h and 0.88 h). 0.2 gave the arm the same path, 0.05 one iteration more.
  double newton_start_descent = 0.1;
  /// Regularized Newton (Levenberg-Marquardt on the LQ model: solveDescent adds mu(t)
  /// times the Gauss-Newton Hessians to the Newton model's). Far from the optimum the
  /// Newton model of a large-residual problem (the puppet) is seldom positive definite:
  /// its Riccati escapes, where the motion is violent. Each failed attempt is retried at
  /// once with mu raised tenfold (from newton_regularization_first) on the segments of
  /// newton_regularization_segment s where it escaped, up to
  /// newton_regularization_retries times; mu(t) is kept for the next Newton iteration and
  /// lowered tenfold after each full step, to 0 below newton_regularization_first / 10
  /// (pure Newton: its quadratic convergence near the optimum, where the model is
  /// positive definite). 0 retries: pure Newton only.
  int newton_regularization_retries = 0;
  /// The costate the Newton terms are weighted by: "projected" (of the closed loop with
  /// the regulator: the Hessian of the projected cost h(P(xi))) or "open_loop" (of
  /// x' = f(x, u): the Hessian of the Lagrangian; the same at the optimum).
  std::string newton_costate = "projected";
  /// Where the Newton model is not positive definite (its Riccati escapes, or its
  /// direction is no descent), use it convexified: the least addition to its state
  /// curvature that makes its pointwise Hessian positive semidefinite, at the Newton
  /// table's times (LocalModel::tabulateNewtonTerms); So and Ro are Newton's own.
  bool newton_convexify = false;
  /// Steepest-descent iterations take conjugate directions (nonlinear conjugate
  /// gradients, Polak-Ribiere+, preconditioned by the cost's metric): s_k + beta d_k-1,
  /// restarted at beta 0 or where that is not a descent direction.
  bool steepest_conjugate = false;
  /// A steepest full step that lowers the cost by at least 1.5 times what its model
  /// promises is doubled while the cost keeps falling, up to this step (1: off).
  double steepest_extrapolation = 1.0;
  double newton_regularization_first = 0.1;
  double newton_regularization_segment = 0.25;
  /// Simplified Newton: after a full Newton step whose |Dh.zeta| fell below this fraction
  /// of the previous iteration's (the Newton model then fits: the quadratic phase), the
  /// next Newton direction keeps that step's feedback gain Ko and solves only the LQ
  /// solution's affine term about the new iterate (no costate, Newton terms or Riccati
  /// pass: the arm's iteration 11, 8 ms against 35 ms, Dh.zeta -1.61e-4 against the fresh
  /// direction's -1.65e-4; -5.2 % of the morph's instructions, the same 12 iterations).
  /// Kept only once, and a direction that is not a descent one is computed afresh. With
  /// any full Newton step (no ratio) the robustness sweep's noisy and fast motions took
  /// 1 to 5 iterations more (their Newton phases converge slowly, the kept gain was stale);
  /// with 0.1 (and newton_gain_reuse_within) only the tiny-cost one, 5 -> 6 at its
  /// integration noise. 0 turns it off.
  double newton_gain_reuse_ratio = 0.1;
  /// ... and its direction is taken only if its |Dh.zeta| is within this multiple of the
  /// tolerance (times h): the step it makes should be the last one. Its step contracts
  /// |Dh.zeta| by 0.04 to 0.18 (the 10, 40 and 80 s waving morphs), a fresh one by 1.5e-3
  /// to 7.7e-3.
  double newton_gain_reuse_within = 10.0;
  /// Weights of the steepest-descent model: "cost" (the cost's own Hessians 2Q, 2R,
  /// 2P1: Gauss-Newton) or "identity" (I, I, I).
  std::string steepest_metric = "cost";
  /// Newton terms (second derivatives of the dynamics along the iterate) are computed
  /// this far apart in time (s) and interpolated: they only shape the Newton model.
  double newton_table_spacing = 0.05;
  /// Threads for the parallel parts (the Newton terms); 1 = serial.
  int threads = 2;
  /// Armijo: accept gamma when h(P(xi)) <= h + armijo_alpha gamma Dh . zeta.
  double armijo_alpha = 1e-4;
  double armijo_beta = 0.5;            ///< step shrink factor
  /// Steepest-descent searches start one step above the last accepted step (Newton
  /// searches always start at 1): fewer trial projections that blow up.
  int max_line_search_trials = 30;
  /// ... but only after a search with a trial that blew up; after one whose trials only
  /// failed the Armijo test a steepest search starts at 1. The puppet's (config/puppet.yaml):
  /// on cmu-05_12.bvh's 10 s window a conjugate direction whose cost barely fell accepted
  /// 1/512, and the next nine iterations ramped back to 1, each accepted at its first
  /// trial. Off by default: the arm's taut fast drop took 43 iterations with it against 36,
  /// and with the sanitizers' rounding its search ended at the cost's noise unconverged.
  bool steepest_restart_after_armijo = false;
  /// Regulator (projection operator) weights, as multiples of the cost weights.
  double regulator_state_scale = 1.0;
  /// (A soft regulator: a stiff closed loop costs integrator steps everywhere.)
  double regulator_input_scale = 10.0;
  /// The regulator (the projection operator's gain) is kept for the next iteration after
  /// a full step (gamma = 1) while the steps since it was built have lowered the cost by
  /// less than this fraction: the iterate then moved little, and any gain that
  /// stabilizes it defines a valid projection (the iterate is its fixed point). The arm:
  /// 3 of its 13 iterations keep one, -2.8 % of its instructions, the same iterations;
  /// the puppet's 1.0-1.5 s window 8 -> 7 iterations. A kept gain that no longer suits
  /// slows progress without failing: kept after any step, the 10 s puppet's phase of
  /// small steps lost ground (1454.9 against 1442.1 at the iteration limit; with the
  /// full-step rule 1443.0), and kept for good the arm took 50 iterations. A line search
  /// that accepts no step with a kept regulator is repeated with a new one.
  /// 0: a new regulator every iteration.
  double regulator_reuse_decrease = 0.05;
  /// While the regulator is kept, so is the gain Ko of the steepest Riccati last solved
  /// (since the regulator was built), for up to this many iterations in a row: the
  /// steepest direction then solves only its affine term and forward pass. With a gain
  /// from a nearby linearization the direction is the exact steepest one in a nearby
  /// metric (the state weight Qo plus the Riccati's residual with the stale Po); one that
  /// is no descent direction, or within the tolerance, is solved afresh, so convergence
  /// is judged on a fresh one. Without the limit, with regulators kept after every full
  /// step (regulator_reuse_decrease 1e9), the arm's search failed at 39.747 (the optimum:
  /// 39.686). 0: off.
  int steepest_gain_reuse = 3;
  /// A search with a kept regulator stops after this many trials (then the iteration is
  /// repeated with a new one): near the optimum a kept regulator that passes no full or
  /// half step is stale, and halving on to the cost's noise (some ten projections) cost
  /// as much as the rest of a small morph (two random arm motions: 127k -> 82k and 113k
  /// -> 96k forward steps at 2; the waving morph's path is the same; 1: its path moves).
  int kept_regulator_trials = 2;
  /// The regulator Riccati starts this long (s) past T with the dynamics frozen at T.
  double regulator_lead_time = 1.0;
  /// The regulator's gain Kr is kept at T, t0 and the pass's step ends at least this far
  /// apart (s), or where it moved by more than 1 % of its largest entry since the last
  /// one kept, a C2 spline through them (0: at every step end). Any gain that stabilizes
  /// the iterate defines a valid projection, and away from a terminal boundary layer
  /// (removed by the lead time) Kr varies no faster than the linearization (10 ms knots):
  /// the puppet's Adams steps are 2 to 3 ms, and kept at every one its gains were 1440
  /// channels at 4000 to 5000 knots (about 100 MB a regulator, with the line search's
  /// copy for the paired trial twice that; config/puppet.yaml thins them to 5 ms). Thinned
  /// by time alone, a regulator without lead time lost its layer and the arm's projections
  /// blew up; thinned at 5 ms the arm's taut fast drop takes 73 iterations against 36.
  double regulator_gain_spacing = 0.0;
  /// Regulator of the final sampled-input projection (results have inputs linear
  /// between samples; the feedback acts with one sample's delay). As firm as the
  /// projections' own: a softer one (x1e4, the earlier default) let the puppet's result
  /// drift from the optimizer's (0-0.5 s CMU window: 15 % above its cost against 4 %;
  /// 10 s window after 3 iterations: 8x against +0.5 %, or the projection blew up).
  double output_regulator_state_scale = 1.0;
  double output_regulator_input_scale = 10.0;
  /// A descent Riccati solution larger than this (max abs entry) is a conjugate-point
  /// escape: the Newton model is not positive definite, fall back.
  double riccati_bound = 1e9;
  /// A Newton descent Riccati may take at most this many times the steps of the last
  /// steepest-descent Riccati: one that stiffens on its way to a conjugate point fails
  /// early and cheaply.
  double newton_riccati_step_factor = 3.0;
  /// Newton descent Riccati passes integrate with BDF and the Riccati's structured
  /// Newton solver (IntegratorSettings::structured_newton) at riccati_integration's
  /// tolerances, whatever its method: the Newton model's closed loop (cheap inputs
  /// against large costates: high gains) can be stiff where the steepest one is not.
  bool newton_riccati_structured = false;
  /// ... spent in proportion to the horizon covered, this fraction of it from the start
  /// (1: all of it from the start).
  double newton_riccati_budget_floor = 0.2;
  /// Integrator settings of the projections (the admissible trajectories and their
  /// cost), and of the linear-quadratic solves (Riccati, costate, descent direction).
  /// (A trial projection over its step budget counts as failed.)
  /// The trajectories (iterates, descent directions) are stored at the grid's
  /// resolution, refined with the integrator's own step ends in the grid intervals whose
  /// cubic Hermite misses the solution by more than 3x the tolerance (record_refinement;
  /// it also applies to the descent direction's pass): a record that only interpolates
  /// the grid puts a floor under Dh.zeta on motion with features between the samples
  /// (the waving motion with 0.01 rad of noise, smoothed at 5 Hz: `line_search_failed`
  /// at |Dh.zeta| 7e-5 h without; converged in 12 iterations with). The arm's waving
  /// morph keeps 0 to 31 % of the step ends of a pass (+4.7 % instructions, the same 12
  /// iterations). The descent Riccati keeps its gains at every step end (their terminal layers).
  /// Projection steps up to 50 ms: at 10 ms (the grid) most of the arm's early steps sat
  /// at the limit (1.3 % more instructions; the same iterations and cost to 3e-7; the
  /// puppet's 0.25 s window -1 %). The LQ solves keep 10 ms: at 50 ms a 2 s arm morph at
  /// a tolerance past the cost's resolution ended in a failed search, not converged.
  IntegratorSettings state_integration = [] {
    IntegratorSettings s{1e-6, 1e-10, 0.05, 20000, 1e4, true, false, false};
    s.record_refinement = 3.0;
    return s;
  }();
  /// The line-search trial at step gamma integrates at the relative tolerance
  ///   clamp(trial_tolerance_factor gamma |Dh.zeta| / h, state rtol, loosest_trial_tolerance):
  /// far from the optimum a trial's cost need only resolve a decrease of a sizeable
  /// fraction of h, and at 1e-4 a projection takes 40 % of the steps it takes at 1e-6
  /// (the arm's cost then differs by ~2e-6 of h). Near the optimum (gamma |Dh.zeta| <
  /// 1e-3 h with the defaults) the trials, and so the iterates, are at the state tolerance.
  /// 0 turns it off. (The reported result is re-projected at output_integration's
  /// tolerances either way.)
  double trial_tolerance_factor = 1e-3;
  double loosest_trial_tolerance = 1e-4;
  IntegratorSettings riccati_integration{1e-6, 1e-6, 0.01, 20000, 1e12};
  /// The descent direction's forward pass zeta = (z, v), z' = A z + B v, v = -Ko z - vo,
  /// with Dh . zeta as its quadrature. The line search adds the recorded zeta to the
  /// iterate, so Dh . zeta is the slope of the searched curve only to the accuracy of
  /// this pass and of its record (cubic Hermite between the knots kept): near the optimum
  /// the slope is a small sum of large parts. The defaults are the Riccati's tolerances
  /// with the grid and the refinement of the state record (record_refinement 3). A
  /// grid-only record of a busy direction (the puppet on motion capture, 10 ms knots)
  /// kept about half of its effect on the cost (the slope of the searched curve 0.5
  /// of Dh . zeta at a 2 s window's optimum; 0.95 to 0.98 with every step end kept).
  IntegratorSettings direction_integration = [] {
    IntegratorSettings s{1e-6, 1e-6, 0.01, 20000, 1e4, true, false, false};
    s.record_refinement = 3.0;
    return s;
  }();
  /// The regulator Riccati: only a stabilizing, smooth gain is needed (the projection
  /// operator is defined by the gain it is given, and the Newton terms use that same
  /// gain), not an accurate one: loose and long steps. Like riccati_integration, set
  /// `stiff: false` for large models (a dense BDF Jacobian of n(n+1)/2 unknowns).
  IntegratorSettings regulator_integration{1e-4, 1e-4, 0.05, 20000, 1e12};
  /// The result's final projection onto inputs linear between samples (once per
  /// morph): tight, so re-integrating one sample lands on the next to ~1e-8 (the arm;
  /// 1e-5 promised). Explicit Runge-Kutta restarted at every sample (the inputs' slope
  /// changes there): BDF's history spans every kink (the arm: 12869 steps, 19641
  /// right-hand sides and 19638 linear solves, 10 % of the morph; ERK: 1089 steps, 9931
  /// right-hand sides, no linear algebra; the puppet's 0.5 s window 33 -> 6 ms). Set
  /// `explicit_runge_kutta: false` for a model stiff enough to need BDF here.
  IntegratorSettings output_integration{1e-7, 1e-9, 0.01, 20000, 1e4, true, true, false, 0, 1.0, true};
  /// The linearization A(t), B(t) is computed at the grid times and the iterate's knots,
  /// thinned to this spacing (s; a spacing below theirs changes nothing), and
  /// interpolated by a cubic spline. Its
  /// interpolation error is a floor under Dh.zeta: at 20 ms a 2 s arm morph stalled near
  /// 3e-6 of the cost (Newton steps of 1/32, then no acceptable step); at the grid
  /// (10 ms, every knot of a grid-stored iterate) it converges with full Newton steps.
  double linearization_spacing = kDefaultLinearizationSpacing;
  /// ... and this spacing while far from the optimum (the last |Dh.zeta| at least
  /// newton_start_descent h: steepest iterations whose direction need not resolve the
  /// cost to 1e-6): the arm's first 9 of 13 linearizations, a quarter of the knots each
  /// (-6.8 % of its instructions; 20 ms: 13 iterations, the last Newton step at the
  /// cost's noise; 30 to 100 ms: 12). Set it to linearization_spacing to turn it off.
  double far_linearization_spacing = 0.04;
  /// ... where the steepest direction's LQ solves (riccati_integration) also step up to
  /// that spacing, at this multiple of their relative tolerance (the arm: -3 %; the
  /// puppet's 1.0-1.5 s window, with the spacing, -13 %). 1, with the far spacing at
  /// most riccati_integration's max_step (as both at their 10 ms defaults), turns it off.
  double far_riccati_tolerance_scale = 10.0;

  // Constraints (MorphProblem::constraints: taut strings, rig limits) by the relaxed log
  // barrier eps int sum_j beta_delta(c_j - s_j(t)) dt (constraints.hpp). The solve first
  // seeks the unconstrained optimum: if that meets every constraint it is the
  // constrained one too and the barrier never enters. Otherwise barrier phases follow,
  // each warm-started from the last: eps runs from barrier_weight_start to
  // barrier_weight_end (times the tracking cost per second and constraint, h / (T m): the
  // log barrier's duality gap m eps T is then that fraction of h), delta from
  // barrier_relaxation_start (in the margins' scale: the marionette's weight, a limit's
  // range), both times barrier_reduction per phase; delta also below half the least
  // margin once the iterate is feasible (the exact log barrier). Phases before the final
  // weight stop at barrier_phase_tolerance (relative |Dh.zeta|) and are not resampled.
  // At the final weight, while a constraint is still violated, up to
  // barrier_extra_phases more ask the penalty's yield back (the shifts s_j(t): an
  // augmented Lagrangian's multiplier update, updateShift) and halve delta where the
  // violation falls slower than fourfold. max_iterations counts the iterations of all.
  double barrier_weight_start = 1e-2;
  double barrier_weight_end = 1e-5;
  double barrier_relaxation_start = 0.1;
  /// The least tracking cost the barrier's weights scale with: that of a state error of
  /// this size (rad, m, and per s) in every component over the horizon, by the cost's
  /// Gauss-Newton curvature. It serves a motion that the marionette performs exactly
  /// (its tracking cost about 0) but with a string below its min_tension.
  double barrier_scale_state_error = 0.01;
  double barrier_reduction = 0.1;
  double barrier_phase_tolerance = 1e-4;
  /// Phases at the final weight that only lower delta, for an iterate still infeasible
  /// there, before the solve ends saying which constraint it could not meet.
  int barrier_extra_phases = 8;
  /// The margin (in the margins' scale) the extra phases ask of every constraint, so that
  /// the result, resampled onto sampled inputs, keeps them too.
  double barrier_final_margin = 1e-3;
};

/// Whether `name` is a SolverOptions::initial_guess ("given" or "string_tracking"): the
/// one check of the option's values, wherever it is set (YAML, CLI, action goal).
bool isInitialGuess(const std::string& name);

/// Overrides the fields present in the YAML mapping; throws MorphError naming an
/// unknown key or a bad value.
void applyOptions(const YAML::Node& node, SolverOptions& options, const std::string& where);
/// Loads options from a YAML file (its top level or its `optimizer:` mapping).
SolverOptions loadSolverOptions(const std::string& path, SolverOptions defaults = SolverOptions());

}  // namespace marionette_morph
