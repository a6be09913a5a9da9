#include "marionette_morph/pronto/solver.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <future>
#include <limits>
#include <memory>
#include <optional>
#include <thread>

#include "marionette_morph/pronto/lq_solvers.hpp"
#include "marionette_morph/pronto/projection.hpp"

namespace marionette_morph {

const char* toString(DescentMethod method) { return method == DescentMethod::kNewton ? "newton" : "steepest"; }

const char* toString(SolverStatus status) {
  switch (status) {
    case SolverStatus::kConverged: return "converged";
    case SolverStatus::kIterationLimit: return "iteration_limit";
    case SolverStatus::kLineSearchFailed: return "line_search_failed";
    case SolverStatus::kCancelled: return "cancelled";
    case SolverStatus::kFailed: return "failed";
    case SolverStatus::kTimeLimit: return "time_limit";
    case SolverStatus::kConstraintsViolated: return "constraints_violated";
  }
  return "unknown";
}

ProntoSolver::ProntoSolver(const MorphProblem& problem, SolverOptions options)
    : problem_(problem), options_(std::move(options)) {
  problem_.validate();
}

namespace {
/// Adds a remark to an iteration's note ("; " between remarks).
void appendNote(IterationReport& report, const std::string& text) {
  if (text.empty()) return;
  report.note += (report.note.empty() ? "" : "; ") + text;
}

/// What a line-search trial on another thread reads, copied (evaluation caches are per
/// object): the problem (its desired trajectory too), the iterate, the direction, the gain.
struct TrialCopies {
  TrialCopies(const MorphProblem& p, const TrajectoryPair& it, const DescentDirection& d, const FeedbackGain& g)
      : problem(p), iterate(it), direction(d), gain(g) {
    problem.desired = std::make_shared<DesiredTrajectory>(*p.desired);
  }
  MorphProblem problem;
  TrajectoryPair iterate;
  DescentDirection direction;
  FeedbackGain gain;
};

/// What an iteration is to do, decided from the history before anything is computed.
struct IterationPlan {
  bool try_newton = false;         ///< a Newton direction is to be tried
  bool check_by_steepest = false;  ///< Newton predicts convergence: checked by steepest descent first
  bool far_out = false;            ///< far from the optimum: coarse linearization, far LQ settings
};

/// How an iteration's line search ended.
enum class SearchEnd {
  kAccepted,  ///< a step passed: the next iterate is in `SolveRun::accepted_`
  kRepeat,    ///< the iteration is to be repeated (a new regulator, or the iterate re-evaluated)
  kFinished   ///< the solve ended (converged to the cost's resolution, failed or cancelled)
};

/// One solve (ProntoSolver::solve): the iterate and its history, the linearization and
/// regulator about it, the Newton bookkeeping carried between iterations, and the
/// iteration in progress. solve() is the loop; each step of an iteration is a method
/// that returns true when the solve has ended (the result then final, via finish()).
class SolveRun {
 public:
  SolveRun(const MorphProblem& problem, const SolverOptions& options, const IterationCallback& callback,
           const std::atomic<bool>* cancel)
      : problem_(problem), options_(options), callback_(callback), cancel_(cancel), start_(Clock::now()) {
    if (options_.max_wall_time > 0) {
      const auto deadline = start_ + std::chrono::duration_cast<Clock::duration>(
                                         std::chrono::duration<double>(options_.max_wall_time));
      integrator_.setDeadline(deadline);
      side_integrator_.setDeadline(deadline);
    }
    Cost cost = problem_.makeCost();
    if (cost.constantHessian()) {
      running_curvature_ = 0.5 * cost.stateHessianDiagonal().sum();
      terminal_curvature_ = 0.5 * cost.terminalHessianDiagonal().sum();
    } else {
      CostDerivatives at_start;
      cost.runningDerivatives(problem_.start_time, problem_.initial_state,
                              Vector::Zero(problem_.model->numInput()), Hessian::kGaussNewton, at_start);
      running_curvature_ = 0.5 * at_start.lxx.trace();
      terminal_curvature_ = 0.5 * cost.terminalHessian(problem_.initial_state, Hessian::kGaussNewton).trace();
    }
    // Far from the optimum the steepest direction's LQ solves step up to the far knot
    // spacing (their coefficients are cubic between those knots) at a looser tolerance.
    far_options_ = options_;
    far_options_.riccati_integration.relative_tolerance *= options_.far_riccati_tolerance_scale;
    far_options_.riccati_integration.max_step =
        std::max(options_.riccati_integration.max_step, options_.far_linearization_spacing);
    far_options_.direction_integration.relative_tolerance *= options_.far_riccati_tolerance_scale;
    far_options_.direction_integration.max_step =
        std::max(options_.direction_integration.max_step, options_.far_linearization_spacing);
    iterate_tolerance_ = options_.state_integration.relative_tolerance;
    cost_floor_ = costResolution(options_.state_integration.absolute_tolerance);
    // A step moves the state by the descent direction, integrated at the LQ solves'
    // absolute tolerance: below the cost of a state error of that size no progress is resolved.
    resolved_tolerance_ =
        std::max(options_.state_integration.absolute_tolerance, options_.direction_integration.absolute_tolerance);
    resolved_floor_ = costResolution(resolved_tolerance_);
  }

  /// The iterations (run()); anything that throws on the way (dynamics that cannot be
  /// evaluated along an iterate, memory) ends the solve as failed with what it said and
  /// the best admissible iterate so far, not resampled.
  /// A warm start: `initial` is an admissible trajectory, projected with this gain about
  /// it (so it stays where it is on an unstable model; nullptr: open loop).
  void startWithGain(const FeedbackGain* gain) { start_gain_ = gain; }
  /// The intermediate phase of a continuation: the result is the optimizer's own iterate,
  /// not resampled onto sampled inputs.
  void skipResampling() { resample_ = false; }
  /// The regulator of the last iterate, if one was built (after solve()).
  std::optional<FeedbackGain> takeRegulator() { return std::move(regulated_); }

  SolverResult solve(const TrajectoryPair& initial) {
    try {
      return run(initial);
    } catch (const std::exception& e) {
      result_.status = SolverStatus::kFailed;
      result_.message = std::string("the solve failed after ") + std::to_string(result_.iterations) +
                        " iterations: " + e.what() +
                        (result_.trajectory.x.empty() ? "" : " (the result is the best admissible iterate so far)");
      result_.continuous_cost = result_.cost - constraint_cost_;
      splitConstraintCost();
      result_.wall_time_s = elapsed();
      return std::move(result_);
    }
  }

  /// The cost of a state error of `absolute_tolerance` in every component, over the
  /// horizon and at its end: the least cost an integration at that tolerance resolves
  /// (and, of a larger error, a scale for the cost: ProntoSolver::solve's barrier weights).
  /// (e' (H / 2) e for e of that size in every component is absolute_tolerance^2 tr(H) / 2,
  /// with H the cost's Gauss-Newton Hessian: constant for the tracking terms, else taken
  /// at the initial state.)
  double costResolution(double absolute_tolerance) const {
    return absolute_tolerance * absolute_tolerance *
           ((problem_.end_time - problem_.start_time) * running_curvature_ + terminal_curvature_);
  }
 private:
  SolverResult run(const TrajectoryPair& initial) {
    if (startFrom(initial)) return std::move(result_);
    for (int iteration = 0;; ++iteration) {
      report_ = IterationReport();
      report_.iteration = iteration;
      report_.cost = result_.cost;
      if (cancelled()) {
        finish(SolverStatus::kCancelled, "cancelled");
        return std::move(result_);
      }
      phase_start_ = Clock::now();
      const IterationPlan plan = planIteration(iteration);
      LocalModel& local = linearize(plan);
      if (regulateAndSteepestBeside(plan, local)) return std::move(result_);
      if (computeDirection(plan, local)) return std::move(result_);
      if (checkStop(iteration)) return std::move(result_);
      const SearchEnd search = lineSearch();
      if (search == SearchEnd::kFinished) return std::move(result_);
      if (search == SearchEnd::kRepeat) {
        --iteration;
        continue;
      }
      acceptStep(iteration);
    }
  }

 private:
  using Clock = std::chrono::steady_clock;
  // Sampled inputs (linear between samples, the feedback one sample late) cost a little
  // more than the continuous ones (the 10 s puppet: 1.5 %, its 0-0.5 s window: 4 %); a
  // result above this multiple of the optimizer's cost means the output regulator did not
  // hold the sampled inputs near the iterate, and the continuous inputs are kept.
  static constexpr double kMaxResampledCostRatio = 1.5;
  static constexpr const char* kPromptStop =
      " (prompt stop: the inputs are the optimizer's continuous ones, not resampled)";

  double elapsed() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }
  /// Seconds since the last lap (the parts of an iteration).
  double lap() {
    const auto now = Clock::now();
    const double s = std::chrono::duration<double>(now - phase_start_).count();
    phase_start_ = now;
    return s;
  }
  /// The caller asked for a cancel.
  bool cancelRequested() const { return cancel_ && cancel_->load(); }
  /// A cancel was asked for, or the wall-time budget (SolverOptions::max_wall_time) is spent.
  bool cancelled() const { return cancelRequested() || integrator_.pastDeadline(); }
  bool withinTolerance(double descent) const {
    return std::abs(descent) <= options_.tolerance * std::max(result_.cost, 1e-300);
  }
  /// The cost's integration noise: the projections' relative tolerance times the cost,
  /// plus what state errors e of the absolute tolerance make of it: the cost's absolute
  /// resolution, and the cross term 2 int (x - x_d)' Q e, at most 2 sqrt(cost * resolution).
  double costNoise() const {
    const double cost = std::abs(result_.cost);
    return options_.state_integration.relative_tolerance * cost + 2.0 * std::sqrt(cost * cost_floor_) + cost_floor_;
  }
  /// Ends the iteration in progress: its report joins the history and goes to the callback.
  void emit() {
    report_.elapsed_s = elapsed();
    result_.history.push_back(report_);
    if (callback_) callback_(report_);
  }
  /// finish(), for the methods that end the solve: always true.
  bool end(SolverStatus status, const std::string& message) {
    finish(status, message);
    return true;
  }

  /// result_.cost becomes the tracking part of the objective, constraint_cost the rest.
  void splitConstraintCost() {
    result_.constraint_cost = constraint_cost_;
    result_.cost -= constraint_cost_;
  }
  /// The solve's end: status and message, and the best iterate resampled onto inputs
  /// linear between the samples (as the results are read), unless cancelled.
  void finish(SolverStatus status, const std::string& message);
  /// The first iterate: string tracking (if the options ask for it) or `initial`,
  /// projected open loop. True if the solve ended there.
  bool startFrom(const TrajectoryPair& initial);
  /// Newton or steepest descent, and how far out, from the history.
  IterationPlan planIteration(int iteration);
  /// The steepest direction's LQ settings: the far ones far from the optimum.
  const SolverOptions& steepestOptions(const IterationPlan& plan) const {
    return plan.far_out ? far_options_ : options_;
  }
  /// The linearization about the iterate (kept while the iterate is).
  LocalModel& linearize(const IterationPlan& plan);
  /// The regulator (built about the iterate or kept), and on two threads a steepest
  /// direction beside it.
  bool regulateAndSteepestBeside(const IterationPlan& plan, LocalModel& local);
  /// The steepest direction into steepest_ and steepest_lq_: with the kept steepest gain
  /// (use_steepest_gain_), else fresh (its gain kept if the options say so).
  void solveSteepestDirection(LocalModel& local, const SolverOptions& options, CvodesIntegrator& integrator);
  /// The descent direction: the kept Newton gain's, a fresh Newton one, or steepest.
  bool computeDirection(const IterationPlan& plan, LocalModel& local);
  /// Convergence, a non-descent direction, the iteration limit.
  bool checkStop(int iteration);
  /// The Armijo search along the projected curve.
  SearchEnd lineSearch();
  /// The accepted trial becomes the iterate; what is kept for the next iteration.
  void acceptStep(int iteration);
  /// Nonlinear conjugate gradients on the steepest directions (Polak-Ribiere+, in the
  /// cost's metric; SolverOptions::steepest_conjugate): direction_ (the steepest one,
  /// s_k) becomes s_k + beta d_k-1 where that is a descent direction.
  void conjugate(LocalModel& local);

  const MorphProblem& problem_;
  const SolverOptions& options_;
  SolverOptions far_options_;
  const IterationCallback& callback_;
  const std::atomic<bool>* cancel_;
  const Clock::time_point start_;
  Clock::time_point phase_start_;
  CvodesIntegrator integrator_, side_integrator_;
  SolverResult result_;

  // Carried between iterations.
  // The linearization about result_.trajectory (reset when the iterate moves) and the
  // regulator in use (built about it, or kept from an earlier iterate: any stabilizing
  // gain serves): the final resampling reuses them (the regulator if the output
  // regulator's weights are the same).
  std::optional<LocalModel> linearized_;
  std::optional<FeedbackGain> regulated_;
  double regulator_cost_ = 0.0;  // of the iterate `regulated_` was built about
  std::string retry_note_;       // for an iteration repeated with a new regulator
  int newton_not_before_ = 0, newton_wait_ = 1;
  long steepest_riccati_steps_ = 0;  // of the last steepest-descent Riccati (Newton's budget)
  double newton_retry_below_ = std::numeric_limits<double>::infinity();
  // The relative tolerance result_.cost was integrated at: an accepted trial's (looser far
  // from the optimum), or the state tolerance.
  double iterate_tolerance_ = 0.0;
  double constraint_cost_ = 0.0;  // the constraints' barrier part of result_.cost
  const FeedbackGain* start_gain_ = nullptr;  // startWithGain
  bool resample_ = true;
  double running_curvature_ = 0.0, terminal_curvature_ = 0.0;  // tr(H) / 2 (costResolution)
  double cost_floor_ = 0.0;      // the cost's absolute resolution (see the constructor)
  double resolved_tolerance_ = 0.0;  // the larger absolute tolerance of projections and LQ solves
  double resolved_floor_ = 0.0;      // the least cost whose decrease a descent step resolves
  // The feedback gain of the last fresh Newton direction, if it took a full step in the
  // quadratic phase (SolverOptions::newton_gain_reuse_ratio): for the next iteration only.
  std::optional<CubicSpline> kept_newton_gain_;
  // The gain of the last fresh steepest direction: kept with the regulator
  // (SolverOptions::steepest_gain_reuse).
  std::optional<CubicSpline> steepest_gain_;
  bool use_steepest_gain_ = false;  // this iteration's steepest direction is solved with it
  int steepest_gain_uses_ = 0;       // iterations it has served
  bool last_search_blew_up_ = true;  // the last accepted search had a trial that failed to project
  bool convexified_fallback_ = false;  // the iteration is repeated with the convexified Newton direction
  bool newton_search_failed_ = false;  // the iteration is repeated with the steepest direction
  // The Newton model's regularization mu(t) (SolverOptions::newton_regularization_retries):
  // raised where an attempt fails, lowered after full steps.
  RegularizationProfile newton_mu_;

  // Conjugate directions (SolverOptions::steepest_conjugate): the last accepted step's
  // steepest direction s (with Dh . s there) and the direction taken d.
  struct ConjugateMemory {
    bool valid = false;
    DescentDirection steepest, taken;
  } conjugate_;
  DescentDirection latest_steepest_;  // this iteration's steepest direction (for the memory)

  // The iteration in progress.
  IterationReport report_;
  double stationarity_ = 0.0;  // this iteration's Dh.zeta of its steepest or Newton direction: the stopping test's
  bool conjugate_taken_ = false;  // direction_ is a conjugate one
  FeedbackGain* regulator_ = nullptr;  // in regulated_
  bool reuse_regulator_ = false;
  bool steepest_beside_ = false;  // steepest_ was computed on the side thread
  std::string carried_note_;     // retry_note_ as the iteration found it: passed on if it is repeated too
  DescentDirection steepest_, direction_;
  LqOutcome steepest_lq_;
  CubicSpline newton_gains_;     // of a fresh Newton direction, for the next iteration
  ProjectionOutcome accepted_;   // the accepted trial of the iteration in progress
  double gamma_ = 0.0;           // the accepted step
};

void SolveRun::finish(SolverStatus status, const std::string& message) {
  result_.status = status;
  result_.message = message;
  // Integrations stop at the deadline as if cancelled: said as what it is.
  if (status == SolverStatus::kCancelled && !cancelRequested() && integrator_.pastDeadline()) {
    char text[160];
    std::snprintf(text, sizeof text,
                  "stopped at the wall-time limit of %g s (max_wall_time): the best admissible iterate so far",
                  options_.max_wall_time);
    result_.status = status = SolverStatus::kTimeLimit;
    result_.message = text;
  }
  if (!result_.initial_guess_failure.empty())
    result_.message += " (initial guess: the given curve; " + result_.initial_guess_failure + ")";
  result_.continuous_cost = result_.cost - constraint_cost_;
  if ((status == SolverStatus::kCancelled || status == SolverStatus::kTimeLimit) && !result_.trajectory.x.empty()) {
    result_.message += kPromptStop;
  } else if (!result_.trajectory.x.empty() && resample_) {
    // Report with inputs linear between the samples, as the results are read.
    SolverOptions output = options_;
    output.regulator_state_scale = options_.output_regulator_state_scale;
    output.regulator_input_scale = options_.output_regulator_input_scale;
    if (!linearized_)
      linearized_.emplace(problem_, result_.trajectory, options_.threads, options_.linearization_spacing);
    LocalModel& local = *linearized_;
    const bool same_regulator = regulated_ && output.regulator_state_scale == options_.regulator_state_scale &&
                                output.regulator_input_scale == options_.regulator_input_scale;
    FeedbackGain own_gain;
    LqOutcome lq;
    lq.ok = true;
    // Cancellable too: a cancel here returns the continuous iterate at once.
    if (!same_regulator) lq = solveRegulator(local, output, integrator_, own_gain, cancel_);
    const FeedbackGain& gain = same_regulator ? *regulated_ : own_gain;
    ProjectionOutcome sampled;
    if (lq.ok) sampled = projectOntoSampledInputs(problem_, result_.trajectory, gain, options_, integrator_, cancel_);
    if (lq.cancelled || sampled.cancelled) {
      result_.status = SolverStatus::kCancelled;
      result_.message = "cancelled while resampling the result (" + message + ")" + kPromptStop;
    } else if (lq.ok && sampled.ok &&
               sampled.cost <= kMaxResampledCostRatio * result_.cost +
                                   costResolution(options_.output_integration.absolute_tolerance)) {
      result_.trajectory = std::move(sampled.trajectory);
      result_.cost = sampled.cost;
      constraint_cost_ = sampled.constraint_cost;
    } else {
      char drift[160] = "";
      if (lq.ok && sampled.ok)
        std::snprintf(drift, sizeof drift,
                      "the sampled-input projection drifted from the iterate: cost %.6g against the optimizer's %.6g",
                      sampled.cost, result_.cost);
      result_.message +=
          " (inputs not resampled: " + (!lq.ok ? lq.message : !sampled.ok ? sampled.message : drift) + ")";
    }
  }
  splitConstraintCost();
  result_.wall_time_s = elapsed();
}

bool SolveRun::startFrom(const TrajectoryPair& initial) {
  ProjectionOutcome first;
  if (options_.initial_guess == "string_tracking") {
    first = projectStringTracking(problem_, options_.string_tracking_bandwidth, options_, integrator_, cancel_);
    if (first.cancelled) return end(SolverStatus::kCancelled, "cancelled before the first iterate");
    if (first.ok) {
      result_.initial_guess = "string_tracking";
    } else {
      result_.initial_guess_failure = first.message;
    }
  }
  if (result_.initial_guess.empty()) {
    const Curve initial_curve{&initial.x, &initial.u};
    first = project(problem_, initial_curve, start_gain_, options_, integrator_, cancel_);
    result_.initial_guess = "given";
  }
  if (!first.ok) {
    if (first.cancelled) return end(SolverStatus::kCancelled, "cancelled before the first iterate");
    return end(SolverStatus::kFailed, "the initial trajectory cannot be simulated: " + first.message);
  }
  result_.trajectory = std::move(first.trajectory);
  result_.cost = first.cost;
  constraint_cost_ = first.constraint_cost;
  return false;
}

IterationPlan SolveRun::planIteration(int iteration) {
  const std::vector<IterationReport>& history = result_.history;
  const bool newton_ready =
      !history.empty() && (history.back().step == 1.0 || history.back().method == DescentMethod::kNewton);
  // After a failed attempt: wait, and try again only once Dh.zeta has come down.
  const bool newton_due = iteration >= newton_not_before_ &&
                          (history.empty() || std::abs(history.back().descent) < newton_retry_below_);
  // Newton near the optimum: |Dh.zeta| falls quadratically, |D(k+1)| ~ C |D(k)|^2, with
  // C from the last two Newton iterations. When that predicts convergence with a margin
  // of ten, convergence is checked first with the (2-3x cheaper) steepest direction: the
  // same criterion in the Gauss-Newton metric. If that is not met (the metrics differ,
  // and near the cost's resolution both are noisy: on the puppet's 1.0-1.5 s window the
  // steepest |Dh.zeta| was 1.5e-3 where Newton had predicted 9e-5 and then measured
  // 7.6e-4, within the tolerance), the Newton direction is computed after all.
  double predicted_descent = -1.0;
  if (history.size() >= 2) {
    const IterationReport& last = history.back();
    const IterationReport& before = history[history.size() - 2];
    if (last.method == DescentMethod::kNewton && before.method == DescentMethod::kNewton && last.step == 1.0 &&
        before.descent != 0.0)
      predicted_descent = std::abs(last.descent) / (before.descent * before.descent) * last.descent * last.descent;
  }
  // Near enough the optimum that the Newton model can be positive definite: the last
  // |Dh.zeta| (a steepest one: twice the decrease its model promised) a small part of h.
  const bool newton_near =
      !history.empty() && std::abs(history.back().descent) < options_.newton_start_descent * std::abs(result_.cost);
  const bool newton_allowed = iteration >= options_.steepest_iterations && newton_ready && newton_due && newton_near;
  IterationPlan plan;
  plan.check_by_steepest = newton_allowed && predicted_descent >= 0.0 &&
                           predicted_descent <= 0.1 * options_.tolerance * std::abs(result_.cost);
  plan.try_newton = ((newton_allowed && !plan.check_by_steepest) || convexified_fallback_) && !newton_search_failed_;
  if (plan.check_by_steepest) {
    char text[160];
    std::snprintf(text, sizeof text, "convergence checked by steepest descent (Newton predicted |Dh.zeta| %.2g)",
                  predicted_descent);
    report_.note = text;
  }
  // Far from the optimum (the last |Dh.zeta| at least newton_start_descent h: steepest
  // descent only) the linearization's interpolation error does not matter: coarser
  // knots, and the far options for the steepest direction. Nearer, and for every Newton
  // direction and convergence check, the fine ones.
  plan.far_out = !newton_near;
  return plan;
}

LocalModel& SolveRun::linearize(const IterationPlan& plan) {
  // (Kept only when the iteration is repeated with a new regulator: the same iterate.)
  const double spacing = plan.far_out ? std::max(options_.linearization_spacing, options_.far_linearization_spacing)
                                      : options_.linearization_spacing;
  LocalModel& local =
      linearized_ ? *linearized_ : linearized_.emplace(problem_, result_.trajectory, options_.threads, spacing);
  report_.linearization_spacing = local.spacing();
  report_.linearization_s = lap();
  return local;
}

bool SolveRun::regulateAndSteepestBeside(const IterationPlan& plan, LocalModel& local) {
  const SolverOptions& steepest_options = steepestOptions(plan);
  // A steepest-descent direction does not need the regulator: on two threads it is
  // computed beside it, on copies of the problem and iterate (per-object caches).
  steepest_ = DescentDirection();
  steepest_lq_ = LqOutcome();
  // A kept regulator means the iterate moved little since it was built: so does the
  // steepest Riccati's gain, solved about the same iterate.
  use_steepest_gain_ = regulated_.has_value() && steepest_gain_.has_value() &&
                       steepest_gain_uses_ < options_.steepest_gain_reuse;
  if (!use_steepest_gain_) steepest_gain_.reset();
  report_.steepest_gain_kept = use_steepest_gain_;
  std::exception_ptr side_failure;
  std::thread side;
  MorphProblem side_problem;
  TrajectoryPair side_iterate;
  if (!plan.try_newton && options_.threads >= 2) {
    side_problem = problem_;
    side_problem.desired = std::make_shared<DesiredTrajectory>(*problem_.desired);
    side_iterate = result_.trajectory;
    side = std::thread([&, side_local = LocalModel(local, side_problem, side_iterate)]() mutable {
      try {
        solveSteepestDirection(side_local, steepest_options, side_integrator_);
      } catch (...) {
        side_failure = std::current_exception();
      }
    });
  }
  steepest_beside_ = side.joinable();
  reuse_regulator_ = regulated_.has_value();
  report_.regulator_kept = reuse_regulator_;
  appendNote(report_, retry_note_);
  carried_note_ = retry_note_;
  retry_note_.clear();
  regulator_ = reuse_regulator_ ? &*regulated_ : &regulated_.emplace();
  LqOutcome lq;
  lq.ok = true;
  if (!reuse_regulator_) lq = solveRegulator(local, options_, integrator_, *regulator_, cancel_);
  if (side.joinable()) side.join();
  if (side_failure) std::rethrow_exception(side_failure);
  if (!lq.ok) {
    regulated_.reset();
    if (lq.cancelled) return end(SolverStatus::kCancelled, "cancelled");
    return end(SolverStatus::kFailed, lq.message);
  }
  report_.regulator_s = lap();
  return false;
}

void SolveRun::solveSteepestDirection(LocalModel& local, const SolverOptions& options, CvodesIntegrator& integrator) {
  if (use_steepest_gain_) {
    steepest_lq_ = solveDescentWithGain(local, *steepest_gain_, options, integrator, steepest_, cancel_);
    ++steepest_gain_uses_;
    return;
  }
  if (options_.steepest_gain_reuse == 0 || options_.steepest_metric != "cost") {
    steepest_lq_ = solveDescent(local, false, options, integrator, steepest_, cancel_);
    return;
  }
  CubicSpline gains;
  steepest_lq_ = solveDescent(local, false, options, integrator, steepest_, cancel_, 0, &gains);
  steepest_gain_uses_ = 0;
  if (steepest_lq_.ok) steepest_gain_ = std::move(gains);
}

bool SolveRun::computeDirection(const IterationPlan& plan, LocalModel& local) {
  const SolverOptions& steepest_options = steepestOptions(plan);
  bool try_newton = plan.try_newton;
  direction_ = DescentDirection();
  conjugate_taken_ = false;
  newton_gains_ = CubicSpline();
  bool have_direction = false;
  LqOutcome lq;
  // A descent direction, or at the optimum one whose Dh.zeta within the tolerance has
  // either sign (its round-off): that is convergence, not a failed direction.
  auto usable = [&](const LqOutcome& outcome) {
    return outcome.ok && (direction_.descent < 0.0 || withinTolerance(direction_.descent));
  };
  // The steepest direction, computed here unless the side thread has.
  auto solveSteepest = [&] {
    if (!steepest_beside_) solveSteepestDirection(local, steepest_options, integrator_);
  };
  if (plan.check_by_steepest) {
    solveSteepest();
    if (steepest_lq_.ok && !withinTolerance(steepest_.descent)) {
      try_newton = true;  // keep `steepest_` for a fall-back
      char text[160];
      std::snprintf(text, sizeof text, "; not met (steepest |Dh.zeta| %.2g): Newton", std::abs(steepest_.descent));
      report_.note += text;
    }
  }
  // Simplified Newton: after a full Newton step in the quadratic phase the previous
  // direction's feedback gain still fits (the iterate moved little), so only the affine
  // term is solved about the new iterate (SolverOptions::newton_gain_reuse_ratio); if
  // that is not a descent direction, a fresh Newton one is computed.
  if (try_newton && kept_newton_gain_) {
    lq = solveDescentWithGain(local, *kept_newton_gain_, options_, integrator_, direction_, cancel_);
    if (lq.cancelled) return end(SolverStatus::kCancelled, "cancelled");
    // Its step contracts |Dh.zeta| less than a fresh Newton step: used only where it
    // promises to be the last one (SolverOptions::newton_gain_reuse_within).
    const bool last_step =
        std::abs(direction_.descent) <= options_.newton_gain_reuse_within * options_.tolerance * std::abs(result_.cost);
    if (usable(lq) && last_step) {
      have_direction = report_.newton_gain_kept = true;
      report_.method = DescentMethod::kNewton;
      appendNote(report_, "Newton with the last iteration's feedback gain");
    } else if (!usable(lq)) {
      appendNote(report_, lq.ok ? "the last Newton gain kept gave no descent direction: a fresh one"
                                : lq.message + ": a fresh Newton direction");
    } else {
      char text[200];
      std::snprintf(text, sizeof text,
                    "the last Newton gain kept: |Dh.zeta| %.2g, more than %g x the tolerance: a fresh one",
                    std::abs(direction_.descent), options_.newton_gain_reuse_within);
      appendNote(report_, text);
    }
  }
  kept_newton_gain_.reset();
  if (try_newton && !have_direction) {
    const bool only_convexified = convexified_fallback_;  // the exact model was just passed over
    DenseTrajectory costate;
    lq = solveCostate(local, options_.newton_costate == "open_loop" ? nullptr : regulator_, options_, integrator_,
                      costate, cancel_);
    if (lq.ok) {
      local.tabulateNewtonTerms(costate, options_.newton_table_spacing, options_.threads, options_.newton_convexify);
      // Regularized Newton (SolverOptions::newton_regularization_retries): where the
      // Riccati escapes, mu is raised there and the pass resumes (solveDescent); a
      // direction that is not a descent one is computed again with mu raised everywhere.
      if (newton_mu_.values.empty())
        newton_mu_ = RegularizationProfile(problem_.start_time, problem_.end_time, options_.newton_regularization_segment);
      for (int retry = 0; !only_convexified; ++retry) {
        std::string note;
        lq = solveDescent(local, true, options_, integrator_, direction_, cancel_,
                          static_cast<long>(options_.newton_riccati_step_factor * steepest_riccati_steps_),
                          &newton_gains_, &newton_mu_, options_.newton_regularization_retries,
                          options_.newton_regularization_first, &note);
        appendNote(report_, note);
        if (lq.cancelled || usable(lq) || !lq.ok || retry >= 1 || options_.newton_regularization_retries == 0) break;
        for (double& mu : newton_mu_.values) mu = mu > 0.0 ? 10.0 * mu : options_.newton_regularization_first;
        appendNote(report_, "Newton direction was not a descent direction: again with the model regularized everywhere");
      }
      // The convexified Newton model (SolverOptions::newton_convexify) where Newton's own
      // is not positive definite.
      const bool believable = -0.5 * direction_.descent <= std::abs(result_.cost);
      if (options_.newton_convexify && !lq.cancelled && (only_convexified || !(usable(lq) && believable))) {
        if (!only_convexified)
          appendNote(report_, lq.ok ? (direction_.descent >= 0.0 ? "Newton direction was not a descent direction"
                                                                   : "the Newton direction promises more than the cost")
                                    : lq.message);
        local.useConvexifiedNewtonTerms(true);
        lq = solveDescent(local, true, options_, integrator_, direction_, cancel_,
                          static_cast<long>(options_.newton_riccati_step_factor * steepest_riccati_steps_),
                          &newton_gains_);
        char text[120];
        std::snprintf(text, sizeof text, "convexified Newton (largest addition %.3g)", local.largestConvexification());
        appendNote(report_, text);
        if (usable(lq)) report_.newton_convexified = true;
      }
    }
    if (lq.cancelled) return end(SolverStatus::kCancelled, "cancelled");
    // A Newton model that promises more than the whole cost (h + Dh.zeta / 2 < 0 at the
    // full step, for a cost that is a sum of squares) is nearly singular, not a model of
    // it: its direction is as long as it is useless.
    const bool believable = -0.5 * direction_.descent <= std::abs(result_.cost);
    if (usable(lq) && !believable) {
      char text[160];
      std::snprintf(text, sizeof text, "the Newton direction promises more than the cost (Dh.zeta %.3g, cost %.6g): not used",
                    direction_.descent, result_.cost);
      appendNote(report_, text);
    }
    if (usable(lq) && believable) {
      have_direction = true;
      report_.method = DescentMethod::kNewton;
      report_.newton_regularization = newton_mu_.largest();
    } else {
      if (!lq.ok || direction_.descent >= 0.0)
        appendNote(report_, lq.ok ? "Newton direction was not a descent direction" : lq.message);
      // A failed attempt costs a Riccati solve: wait 1, 2, 4, ... iterations, and until
      // |Dh.zeta| is below 0.3 of what it was (the Newton model is not positive
      // definite this far out).
      newton_not_before_ = report_.iteration + 1 + newton_wait_;
      newton_wait_ *= 2;
      newton_retry_below_ = 0.3 * std::abs(result_.history.back().descent);
    }
  }
  if (!have_direction) {
    if (!plan.check_by_steepest) solveSteepest();
    // The kept gain's direction is the steepest one of a nearby metric: one that is no
    // descent, failed, or would stop the solve is computed afresh (convergence is
    // judged on the fresh one).
    if (use_steepest_gain_ && (!steepest_lq_.ok || !(steepest_.descent < 0.0) || withinTolerance(steepest_.descent))) {
      if (steepest_lq_.cancelled) return end(SolverStatus::kCancelled, "cancelled");
      char text[200];
      if (steepest_lq_.ok)
        std::snprintf(text, sizeof text, "the kept steepest gain gave Dh.zeta %.3g: a fresh steepest direction",
                      steepest_.descent);
      else
        std::snprintf(text, sizeof text, "the kept steepest gain: %s: a fresh steepest direction",
                      steepest_lq_.message.c_str());
      appendNote(report_, text);
      use_steepest_gain_ = report_.steepest_gain_kept = false;
      steepest_gain_.reset();
      solveSteepestDirection(local, steepest_options, integrator_);
    }
    lq = steepest_lq_;
    direction_ = std::move(steepest_);
    if (!lq.ok) {
      if (lq.cancelled) return end(SolverStatus::kCancelled, "cancelled");
      return end(SolverStatus::kFailed, lq.message);
    }
    // Newton's budget is in steps of a Riccati at the fine settings: a far one takes
    // about half as many (the arm's iteration 0, the same iterate: 624 against 1247;
    // its iteration 8 with and without the far settings: 997 against 1907); by its own
    // count the arm's first Newton Riccati (2113 steps) would have had 1.4x its steps,
    // not the 3x meant.
    if (!use_steepest_gain_) steepest_riccati_steps_ = lq.riccati_steps * (plan.far_out ? 2 : 1);
    report_.method = DescentMethod::kSteepest;
    stationarity_ = direction_.descent;
    if (options_.steepest_conjugate) {
      latest_steepest_ = direction_;
      if (conjugate_.valid) conjugate(local);
    }
  } else {
    stationarity_ = direction_.descent;
  }
  report_.descent = stationarity_;
  report_.direction_s = lap();
  return false;
}

bool SolveRun::checkStop(int iteration) {
  if (withinTolerance(stationarity_)) {
    emit();
    char text[100];
    std::snprintf(text, sizeof text, "converged: |Dh.zeta| = %.6g <= tolerance * cost", std::abs(stationarity_));
    return end(SolverStatus::kConverged, text);
  }
  // A cost below what a step resolves (a motion the marionette performs to within the
  // integrations' absolute tolerance, e.g. one that holds the rest pose): no decrease
  // can be measured, so none is sought (a relative test on Dh.zeta would chase noise).
  if (result_.cost < resolved_floor_) {
    emit();
    char text[300];
    std::snprintf(text, sizeof text,
                  "converged: the cost %.3g is below what a descent step resolves, %.3g (the cost of a state error "
                  "of the integrations' absolute tolerance, %.3g, everywhere): the marionette performs the desired "
                  "motion to that tolerance",
                  result_.cost, resolved_floor_, resolved_tolerance_);
    return end(SolverStatus::kConverged, text);
  }
  const double cost_noise = costNoise();
  if (direction_.descent >= 0.0) {
    // A steepest Dh.zeta is -zeta' W zeta < 0 in exact arithmetic: a non-negative one
    // at the level of the cost's integration error is the derivative's own resolution.
    emit();
    if (direction_.descent <= 10.0 * cost_noise) {
      char text[200];
      std::snprintf(text, sizeof text,
                    "converged to the derivative's resolution: the steepest Dh.zeta is %.3g, at the cost's "
                    "integration error (tolerance * cost = %.3g)",
                    direction_.descent, options_.tolerance * result_.cost);
      return end(SolverStatus::kConverged, text);
    }
    return end(SolverStatus::kFailed, "no descent direction (Dh.zeta = " + std::to_string(direction_.descent) + ")");
  }
  if (iteration >= options_.max_iterations) {
    emit();
    return end(SolverStatus::kIterationLimit,
               "stopped at the iteration limit (" + std::to_string(options_.max_iterations) + ")");
  }
  return false;
}

SearchEnd SolveRun::lineSearch() {
  // The Armijo search along the projected curve. On two threads the trials go in pairs
  // (gamma, beta gamma) side by side, the second on copies of everything it reads
  // (per-object caches); the first acceptable trial in the serial order wins, so the
  // result does not depend on the thread count.
  // Near the optimum the decrease a trial must show falls to the cost's integration
  // noise (about the state tolerance times the cost): trials below it are pointless.
  const DescentDirection& direction = direction_;
  const FeedbackGain& regulator = *regulator_;
  const double cost_noise = costNoise();
  bool accepted = false;
  double gamma = 1.0;
  // A steepest search starts one step above the step the last one accepted: fewer
  // trials that blow up. With steepest_restart_after_armijo, only after a search whose
  // trials blew up (the region's dynamics cut the steps); after one whose trials only
  // failed the Armijo test it starts at 1 (SolverOptions).
  if (report_.method == DescentMethod::kSteepest && !result_.history.empty() && result_.history.back().step > 0.0 &&
      (last_search_blew_up_ || !options_.steepest_restart_after_armijo))
    gamma = std::min(1.0, result_.history.back().step / options_.armijo_beta);
  bool blew_up = false;  // a trial of this search failed to project
  std::string last_failure;
  // The iterate's cost that the last judged trial implies through the local model
  // (Newton: h + Dh.zeta (gamma - gamma^2 / 2), steepest: h + gamma Dh.zeta), exact to
  // O(gamma^2) at the last (smallest) trial: its distance from a cost of the iterate is
  // that evaluation's noise.
  std::optional<double> trial_implied_cost;
  auto trial_deviation = [&](double iterate_cost) {
    return trial_implied_cost ? std::abs(*trial_implied_cost - iterate_cost) : 0.0;
  };
  // A trial at gamma must resolve a decrease of about gamma |Dh.zeta|: its projection
  // integrates at a relative tolerance in proportion (SolverOptions::trial_tolerance_factor).
  auto trial_tolerance = [&](double g) {
    const double tight = options_.state_integration.relative_tolerance;
    if (!(options_.trial_tolerance_factor > 0.0)) return tight;
    return std::clamp(options_.trial_tolerance_factor * g * std::abs(direction.descent) /
                          std::max(std::abs(result_.cost), 1e-300),
                      tight, std::max(options_.loosest_trial_tolerance, tight));
  };
  auto trial_options = [&](double g) {
    SolverOptions o = options_;
    o.state_integration.relative_tolerance = trial_tolerance(g);
    return o;
  };
  std::optional<TrialCopies> copies;
  if (options_.threads >= 2 && options_.max_line_search_trials >= 2)
    copies.emplace(problem_, result_.trajectory, direction, regulator);
  auto judge = [&](ProjectionOutcome& candidate, double g, int trial) {
    report_.line_search_trials = trial + 1;
    if (std::getenv("MORPH_DEBUG_LINE_SEARCH"))
      std::fprintf(stderr, "  trial gamma %.4g: %s %.10g\n", g, candidate.ok ? "cost" : candidate.message.c_str(),
                   candidate.cost);
    if (!candidate.ok) {
      last_failure = candidate.message;
      blew_up = true;
      return false;
    }
    const double curvature = report_.method == DescentMethod::kNewton ? 0.5 * g * g : 0.0;
    trial_implied_cost = candidate.cost - direction.descent * (g - curvature);
    if (candidate.cost > result_.cost + options_.armijo_alpha * g * direction.descent) return false;
    accepted_ = std::move(candidate);
    gamma = g;
    report_.trial_tolerance = trial_tolerance(g);
    return true;
  };
  auto below_noise = [&](double g) { return g * std::abs(direction.descent) < 0.1 * cost_noise; };
  // A search that reaches the noise measures it: the iterate re-projected with this
  // iteration's regulator (its cost so far came from the previous one's), and the last
  // trial's deviation from the local model. If either is as large as the decrease the
  // direction promises (|Dh.zeta| / 2 for a full Newton step), the cost cannot resolve
  // further progress: converged to the cost's resolution (said so in the message), not
  // a failed search. Unless the deviation is far beyond any integration noise (1e-3 of
  // h, or 10x the tolerance's share if that is larger): then this iteration's regulator
  // does not reproduce the iterate (its closed loop diverges from it) and no step can
  // be resolved: a failed search that says so, never a convergence.
  double resolution = -1.0;  // measured (>= 0) only with base_projection
  std::optional<ProjectionOutcome> base_projection;  // the iterate re-projected at the state tolerance
  const double noise_limit = std::max(1e-3 * std::abs(result_.cost), 10.0 * cost_noise);
  // With a kept regulator only the first kept_regulator_trials trials: a kept one that
  // does not pass them is likelier stale than the step too long (SolverOptions).
  const int trial_limit = reuse_regulator_ ? std::min(options_.max_line_search_trials, options_.kept_regulator_trials)
                                           : options_.max_line_search_trials;
  int trial = 0;  // trials made
  while (trial < trial_limit && !accepted) {
    if (below_noise(gamma)) {
      const Curve here{&result_.trajectory.x, &result_.trajectory.u};
      ProjectionOutcome base = project(problem_, here, &regulator, options_, integrator_, cancel_);
      if (base.cancelled) {
        emit();
        end(SolverStatus::kCancelled, "cancelled");
        return SearchEnd::kFinished;
      }
      if (base.ok) {
        resolution = std::max(std::abs(base.cost - result_.cost), trial_deviation(result_.cost));
        base_projection = std::move(base);
      }
      break;
    }
    const bool paired = copies && trial + 1 < trial_limit;
    const double second_gamma = gamma * options_.armijo_beta;
    std::atomic<bool> stop_second{false};
    std::future<ProjectionOutcome> second;
    if (paired)
      second = std::async(std::launch::async, [&] {
        const Curve curve{&copies->iterate.x, &copies->iterate.u, &copies->direction.z, &copies->direction.v,
                          second_gamma};
        return project(copies->problem, curve, &copies->gain, trial_options(second_gamma), side_integrator_,
                       &stop_second);
      });
    const Curve curve{&result_.trajectory.x, &result_.trajectory.u, &direction.z, &direction.v, gamma};
    ProjectionOutcome first = project(problem_, curve, &regulator, trial_options(gamma), integrator_, cancel_);
    const bool first_accepted = !first.cancelled && judge(first, gamma, trial);
    if (paired) {
      if (first_accepted || first.cancelled) stop_second = true;
      // The second trial watches its own flag: pass a cancel on to it while waiting.
      while (second.wait_for(std::chrono::milliseconds(1)) != std::future_status::ready)
        if (cancelled()) stop_second = true;
    }
    ProjectionOutcome second_outcome = paired ? second.get() : ProjectionOutcome();
    if (first.cancelled || (paired && !first_accepted && second_outcome.cancelled)) {
      emit();
      end(SolverStatus::kCancelled, "cancelled");
      return SearchEnd::kFinished;
    }
    accepted = first_accepted || (paired && judge(second_outcome, second_gamma, trial + 1));
    if (!accepted) gamma = paired ? second_gamma * options_.armijo_beta : second_gamma;
    trial += paired ? 2 : 1;
  }
  if (accepted) {
    // A steepest full step that lowered the cost by much more than its model promised
    // (h + gamma Dh.zeta + gamma^2 q / 2, q = -Dh.zeta at the LQ solution: -Dh.zeta / 2
    // at gamma = 1): the cost curves less along the direction than its metric says (a
    // long flat valley). Longer steps while they keep lowering it
    // (SolverOptions::steepest_extrapolation).
    if (options_.steepest_extrapolation > 1 && report_.method == DescentMethod::kSteepest && gamma == 1.0) {
      double previous = result_.cost;
      while (gamma < options_.steepest_extrapolation &&
             previous - accepted_.cost >= 0.75 * gamma * std::abs(direction.descent)) {
        const double longer = 2.0 * gamma;
        const Curve curve{&result_.trajectory.x, &result_.trajectory.u, &direction.z, &direction.v, longer};
        ProjectionOutcome trial_outcome = project(problem_, curve, &regulator, trial_options(longer), integrator_, cancel_);
        if (trial_outcome.cancelled) {
          emit();
          end(SolverStatus::kCancelled, "cancelled");
          return SearchEnd::kFinished;
        }
        ++report_.line_search_trials;
        if (!trial_outcome.ok || !(trial_outcome.cost < accepted_.cost)) break;
        previous = accepted_.cost;
        accepted_ = std::move(trial_outcome);
        gamma = longer;
        report_.trial_tolerance = trial_tolerance(gamma);
      }
    }
    gamma_ = gamma;
    last_search_blew_up_ = blew_up;
    return SearchEnd::kAccepted;
  }
  if (reuse_regulator_) {
    // Not judged with a kept regulator: the iteration again, with a new one.
    regulated_.reset();
    retry_note_ = "no step was accepted with the kept regulator in " + std::to_string(trial) +
                  (trial == 1 ? " trial" : " trials") + ": again with a new one";
    return SearchEnd::kRepeat;
  }
  if (resolution > noise_limit) {
    char text[400];
    std::snprintf(text, sizeof text,
                  "the Armijo search found no acceptable step: the projection with this iteration's regulator "
                  "does not reproduce the iterate (re-projected cost %.6g, the iterate's %.6g; trials at small "
                  "steps deviate from the local model by %.3g): its feedback does not stabilize the iterate "
                  "(see the regulator options)",
                  base_projection->cost, result_.cost, trial_deviation(result_.cost));
    appendNote(report_, text);
    emit();
    end(SolverStatus::kLineSearchFailed, text);
    return SearchEnd::kFinished;
  }
  // The iterate's cost from a trial looser than the state tolerance can sit below its
  // true value by more than the next step's decrease (seen: 1e-3 below the optimum's
  // cost, the next Newton step promising 1.4e-4): no step then passes, and the gap
  // would read as the cost's resolution, or (a smaller gap that still swallows the
  // step's actual decrease: the waving motion sampled at 200 Hz, 3e-5 below, the full
  // Newton step's 1.6e-5) as a failed search. The iterate re-projected at the state
  // tolerance replaces it (it is admissible, and its cost is the accurate one) and the
  // iteration is repeated, once per such iterate; a resolution the last trial's own
  // deviation (from the local model about the accurate cost) shows stays a convergence.
  const bool tight_iterate = iterate_tolerance_ <= options_.state_integration.relative_tolerance;
  if (!tight_iterate && base_projection && trial_deviation(base_projection->cost) < 0.5 * std::abs(direction.descent)) {
    char text[300];
    std::snprintf(text, sizeof text,
                  "the iterate re-evaluated: its cost %.10g came from a trial at relative tolerance %.2g, at the "
                  "state tolerance it is %.10g, and no step passed against it: the iteration again",
                  result_.cost, iterate_tolerance_, base_projection->cost);
    retry_note_ = carried_note_.empty() ? text : carried_note_ + "; " + text;
    linearized_.reset();  // it refers to the iterate being replaced
    result_.trajectory = std::move(base_projection->trajectory);
    result_.cost = base_projection->cost;
    constraint_cost_ = base_projection->constraint_cost;
    iterate_tolerance_ = options_.state_integration.relative_tolerance;
    return SearchEnd::kRepeat;
  }
  if (resolution >= 0.5 * std::abs(direction.descent)) {
    char text[200];
    std::snprintf(text, sizeof text,
                  "converged to the cost's resolution: |Dh.zeta| = %.3g promises less than the cost's evaluation "
                  "noise %.3g (tolerance * cost = %.3g)",
                  std::abs(direction.descent), resolution, options_.tolerance * result_.cost);
    appendNote(report_, text);
    emit();
    end(SolverStatus::kConverged, text);
    return SearchEnd::kFinished;
  }
  const std::string failure =
      "the Armijo search found no acceptable step" +
      (last_failure.empty() ? std::string(below_noise(gamma) ? " above the cost's integration noise" : "")
                            : " (" + last_failure + ")");
  // A steepest (or conjugate) direction whose search fails far from the optimum: the
  // cost curves along it far more than its metric says (the dynamics' own curvature,
  // near a configuration where the strings lose their hold). The iteration again with
  // the convexified Newton direction, which models that curvature
  // (SolverOptions::newton_convexify).
  // A fresh Newton direction whose search fails (its model, at this iterate, not good
  // enough for the step it asks): the iteration again with the steepest direction,
  // Newton waiting as after a failed attempt.
  if (report_.method == DescentMethod::kNewton && !report_.newton_gain_kept && !newton_search_failed_) {
    newton_search_failed_ = true;
    newton_not_before_ = report_.iteration + 1 + newton_wait_;
    newton_wait_ *= 2;
    retry_note_ = failure + " along the Newton direction: again with the steepest one";
    return SearchEnd::kRepeat;
  }
  if (conjugate_taken_) {  // a conjugate direction: again with the steepest one
    conjugate_.valid = false;
    retry_note_ = failure + " along the conjugate direction: again with the steepest one";
    return SearchEnd::kRepeat;
  }
  if (options_.newton_convexify && report_.method == DescentMethod::kSteepest && !convexified_fallback_) {
    convexified_fallback_ = true;
    retry_note_ = failure + ": again with the convexified Newton direction";
    return SearchEnd::kRepeat;
  }
  emit();
  end(SolverStatus::kLineSearchFailed, failure);
  return SearchEnd::kFinished;
}

namespace {
/// a + scale b at the union of their knots (values and derivatives).
DenseTrajectory combined(const DenseTrajectory& a, const DenseTrajectory& b, double scale) {
  std::vector<double> times = a.times();
  times.insert(times.end(), b.times().begin(), b.times().end());
  std::sort(times.begin(), times.end());
  times.erase(std::unique(times.begin(), times.end(), [](double x, double y) { return std::abs(x - y) < 1e-12; }),
              times.end());
  const int n = a.dimension();
  DenseTrajectory out(n);
  Vector ya(n), da(n), yb(n), db(n);
  for (const double t : times) {
    a.evaluate(t, ya, da);
    b.evaluate(t, yb, db);
    out.append(t, ya + scale * yb, da + scale * db);
  }
  return out;
}
}  // namespace

void SolveRun::conjugate(LocalModel& local) {
  const double previous = conjugate_.steepest.descent;  // Dh_k-1 . s_k-1 < 0
  const double cross = descentDerivative(local, conjugate_.steepest.z, conjugate_.steepest.v);  // Dh_k . s_k-1
  // beta = g_k' M^-1 (g_k - g_k-1) / g_k-1' M^-1 g_k-1, with g' M^-1 g = -Dh . s and
  // g_k' M^-1 g_k-1 = -Dh_k . s_k-1 (the metric taken as the same at both iterates).
  const double beta = std::max(0.0, (cross - direction_.descent) / -previous);
  char text[160];
  if (!(beta > 0.0)) {
    appendNote(report_, "conjugate: beta 0 (a steepest step)");
    return;
  }
  const double along = descentDerivative(local, conjugate_.taken.z, conjugate_.taken.v);  // Dh_k . d_k-1
  const double descent = direction_.descent + beta * along;
  if (!(descent <= 0.2 * direction_.descent)) {
    std::snprintf(text, sizeof text, "conjugate: beta %.3g gives Dh.zeta %.3g against the steepest %.3g: steepest", beta,
                  descent, direction_.descent);
    appendNote(report_, text);
    return;
  }
  DescentDirection d;
  d.z = combined(direction_.z, conjugate_.taken.z, beta);
  d.v = combined(direction_.v, conjugate_.taken.v, beta);
  d.descent = descent;
  std::snprintf(text, sizeof text, "conjugate: beta %.3g, Dh.zeta %.3g (steepest %.3g)", beta, descent, direction_.descent);
  appendNote(report_, text);
  direction_ = std::move(d);
  conjugate_taken_ = true;
}

void SolveRun::acceptStep(int iteration) {
  report_.step = gamma_;
  convexified_fallback_ = false;
  newton_search_failed_ = false;
  // The conjugate memory: this step's steepest direction and the direction taken.
  if (options_.steepest_conjugate && report_.method == DescentMethod::kSteepest) {
    conjugate_.valid = true;
    conjugate_.steepest = std::move(latest_steepest_);
    conjugate_.taken = direction_;
  } else {
    conjugate_.valid = false;
  }
  report_.line_search_s = lap();
  // A full fresh Newton step in the quadratic phase: its gain serves the next direction.
  const bool fresh_newton = report_.method == DescentMethod::kNewton && !report_.newton_gain_kept;
  if (fresh_newton && gamma_ == 1.0)
    for (double& mu : newton_mu_.values) {
      mu *= 0.1;
      if (mu < 0.1 * options_.newton_regularization_first) mu = 0.0;
    }
  if (fresh_newton && gamma_ == 1.0 && !result_.history.empty() &&
      std::abs(direction_.descent) < options_.newton_gain_reuse_ratio * std::abs(result_.history.back().descent))
    kept_newton_gain_ = std::move(newton_gains_);
  emit();
  linearized_.reset();  // it refers to the iterate being replaced
  // Full steps that lowered the cost by little since the regulator was built moved
  // the iterate little: it still holds the next one
  // (SolverOptions::regulator_reuse_decrease).
  if (!reuse_regulator_) regulator_cost_ = result_.cost;
  const bool keep_regulator = gamma_ == 1.0 && regulator_cost_ - accepted_.cost <
                                                   options_.regulator_reuse_decrease * std::abs(accepted_.cost);
  if (!keep_regulator) regulated_.reset();
  result_.trajectory = std::move(accepted_.trajectory);
  result_.cost = accepted_.cost;
  constraint_cost_ = accepted_.constraint_cost;
  iterate_tolerance_ = report_.trial_tolerance;
  result_.iterations = iteration + 1;
}

}  // namespace

namespace {
/// The solve ended where no further phase can help (cancel, time, no budget). A phase
/// that failed (no descent direction, dynamics that could not be evaluated) still leaves
/// an admissible iterate that the next phase may start from.
bool finalStatus(SolverStatus status) {
  return status == SolverStatus::kCancelled || status == SolverStatus::kTimeLimit ||
         status == SolverStatus::kIterationLimit;
}

/// "tension of 'string' >= 0.1 N: 0.03 N at 1.25 s" for the least margin of a report.
std::string describeViolation(const Model& model, const ConstraintSet& set, const ConstraintReport& report) {
  if (report.least_constraint < 0) return "";
  char text[160];
  const int j = report.least_constraint;
  if (j < set.min_tension.size())
    std::snprintf(text, sizeof text, ": %.4g N at %.3f s", report.least_tension[j], report.least_tension_time[j]);
  else
    std::snprintf(text, sizeof text, ": %.4g m outside at %.3f s", -report.least_margin * set.scale(j), report.least_time);
  return set.describe(model, j) + text;
}

/// The unconstrained solve. String tracking's first iterate can be admissible and still
/// lead nowhere: on cmu-01_01 from 10 to 20 s its strings push with 19 kN and the line
/// search fails after 6 iterations, where the rest start converges. When a solve from
/// string tracking ends failed or with a failed line search, it starts again from the
/// given curve (as when string tracking cannot be simulated), the result saying why;
/// the second solve has what is left of the wall-time budget. `run` gets the solve that
/// gave the result.
SolverResult solveUnconstrained(const MorphProblem& problem, const SolverOptions& options,
                                const IterationCallback& callback, const std::atomic<bool>* cancel,
                                const TrajectoryPair& initial, std::unique_ptr<SolveRun>& run) {
  run = std::make_unique<SolveRun>(problem, options, callback, cancel);
  SolverResult result = run->solve(initial);
  const bool cancelled = cancel && cancel->load();
  const bool failed =
      result.status == SolverStatus::kFailed || result.status == SolverStatus::kLineSearchFailed;
  if (!failed || result.initial_guess != "string_tracking" || cancelled) return result;
  SolverOptions given = options;
  given.initial_guess = "given";
  if (options.max_wall_time > 0) given.max_wall_time = std::max(options.max_wall_time - result.wall_time_s, 1e-3);
  run = std::make_unique<SolveRun>(problem, given, callback, cancel);
  SolverResult again = run->solve(initial);
  again.initial_guess_failure = "the solve from string tracking ended " + std::string(toString(result.status)) +
                                " after " + std::to_string(result.iterations) + " iterations: " + result.message;
  again.message += " (initial guess: the given curve; " + again.initial_guess_failure + ")";
  again.wall_time_s += result.wall_time_s;
  return again;
}

}  // namespace

SolverResult ProntoSolver::solve(const TrajectoryPair& initial, const IterationCallback& callback,
                                 const std::atomic<bool>* cancel) {
  if (!problem_.constraints || problem_.constraints->empty()) {
    std::unique_ptr<SolveRun> run;
    return solveUnconstrained(problem_, options_, callback, cancel, initial, run);
  }
  return solveConstrained(initial, callback, cancel);
}

// The barrier continuation (SolverOptions::barrier_*): the unconstrained optimum first;
// if it violates a constraint, phases of decreasing eps and delta, each a PRONTO solve
// warm-started from the last phase's iterate with the regulator about it.
SolverResult ProntoSolver::solveConstrained(const TrajectoryPair& initial, const IterationCallback& callback,
                                            const std::atomic<bool>* cancel) const {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  const auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };
  const Model& model = *problem_.model;
  const ConstraintSet& set = *problem_.constraints;
  std::vector<IterationReport> history;
  int iterations = 0;
  double phase_weight = 0.0, phase_start_s = 0.0;
  int phase_number = 0;
  std::string phase_note;  // said in the first report of a barrier phase
  const auto renumber = [&](IterationReport& report) {
    if (report.iteration == 0 && !phase_note.empty())
      report.note = report.note.empty() ? phase_note : phase_note + "; " + report.note;
    report.iteration += iterations;
    report.barrier_weight = phase_weight;
    report.barrier_phase = phase_number;
    report.elapsed_s += phase_start_s;
  };
  const IterationCallback relay = [&](const IterationReport& report) {
    if (!callback) return;
    IterationReport shifted = report;
    renumber(shifted);
    callback(shifted);
  };
  // A phase's history joins the solve's, numbered on.
  const auto absorb = [&](SolverResult& phase) {
    for (IterationReport report : phase.history) {
      renumber(report);
      history.push_back(report);
    }
    iterations += phase.iterations;
  };

  std::unique_ptr<SolveRun> unconstrained_run;
  SolverResult result = solveUnconstrained(problem_, options_, relay, cancel, initial, unconstrained_run);
  SolveRun& unconstrained = *unconstrained_run;
  const std::string initial_guess = result.initial_guess, initial_failure = result.initial_guess_failure;
  absorb(result);
  result.constraint_report = checkConstraints(model, set, result.trajectory.x, result.trajectory.u);
  std::optional<FeedbackGain> gain = unconstrained.takeRegulator();
  if (!result.constraint_report.feasible() && !finalStatus(result.status) && !result.trajectory.x.empty()) {
    const double horizon = std::max(problem_.end_time - problem_.start_time, 1e-9);
    // The barrier's weights are in proportion to the tracking cost per second and
    // constraint. A motion the marionette performs exactly (its cost about 0) would give
    // weights whose barrier no integration resolves: there the scale is the cost of a
    // state error of barrier_scale_state_error in every component.
    const double least_scale = unconstrained.costResolution(options_.barrier_scale_state_error);
    const double scale = std::max(std::abs(result.cost), least_scale) / (horizon * set.count());
    const double eps_end = options_.barrier_weight_end * scale;
    double eps = options_.barrier_weight_start * scale;
    double delta = options_.barrier_relaxation_start;
    std::shared_ptr<ConstraintShift> shift;  // none until the final weight leaves a violation
    double last_violation = std::numeric_limits<double>::infinity();
    bool stiffened = false, may_stiffen = true;
    // Of the phases at the final weight, the result that violates its constraints least:
    // the one returned if none meets them.
    std::optional<SolverResult> least_violating;
    TrajectoryPair iterate = std::move(result.trajectory);
    int extra = 0;
    for (int phase = 1;; ++phase) {
      const bool last = eps <= eps_end * (1.0 + 1e-12);
      MorphProblem barrier_problem = problem_;
      auto cost = std::make_shared<CostModel>(*problem_.cost);
      cost->terms.push_back(makeConstraintBarrier(model, problem_.constraints, eps, delta, shift));
      barrier_problem.cost = cost;
      SolverOptions options = options_;
      options.max_iterations = std::max(options_.max_iterations - iterations, 0);
      options.tolerance = last ? options_.tolerance : std::max(options_.barrier_phase_tolerance, options_.tolerance);
      options.initial_guess = "given";
      options.steepest_iterations = 0;
      // The barrier turns sharply where a margin nears zero: every linearization at the
      // fine spacing.
      options.far_linearization_spacing = options_.linearization_spacing;
      if (options_.max_wall_time > 0) options.max_wall_time = std::max(options_.max_wall_time - elapsed(), 1e-3);
      phase_weight = eps;
      phase_number = phase;
      phase_start_s = elapsed();
      char note[200];
      std::snprintf(note, sizeof note, "constraints: barrier phase %d, eps %.3g, delta %.3g%s", phase, eps, delta,
                    shift ? ", with the margins asked back" : "");
      phase_note = note;
      SolveRun run(barrier_problem, options, relay, cancel);
      run.startWithGain(gain ? &*gain : nullptr);
      if (!last) run.skipResampling();
      result = run.solve(iterate);
      absorb(result);
      result.barrier_phases = phase;
      result.barrier_weight = eps;
      result.barrier_relaxation = delta;
      result.constraint_report = checkConstraints(model, set, result.trajectory.x, result.trajectory.u);
      if (last && !result.trajectory.x.empty() &&
          (!least_violating || result.constraint_report.least_margin > least_violating->constraint_report.least_margin)) {
        least_violating = result;
        least_violating->history.clear();
      }
      if (finalStatus(result.status) || result.trajectory.x.empty()) break;
      const bool feasible = result.constraint_report.feasible();
      if (last && feasible && result.converged()) break;
      if (eps <= eps_end * (1.0 + 1e-12) && ++extra > options_.barrier_extra_phases) {
        if (!feasible) {
          result.status = SolverStatus::kConstraintsViolated;
        }
        break;
      }
      iterate = std::move(result.trajectory);
      gain = run.takeRegulator();
      if (!last) {
        eps = std::max(eps * options_.barrier_reduction, eps_end);
        delta *= options_.barrier_reduction;
        // Feasible: the exact log barrier from here on (delta below every margin).
        const double inside = result.constraint_report.least_margin;
        if (inside > 0) delta = std::min(delta, 0.5 * inside);
      }
      // Still infeasible at the final weight: ask for the penalty's yield back where it
      // was seen (a new table each time: the terms of earlier phases keep theirs).
      if (!feasible && last) {
        // ... and stiffen the penalty where the violation does not fall fast.
        // (A shift s stands for the multiplier s eps / delta^2: it keeps it.)
        // A stiffer penalty that made the line search fail is taken back, and the penalty
        // is not stiffened again.
        const double violation = -result.constraint_report.least_margin;
        auto raised = shift ? std::make_shared<ConstraintShift>(*shift) : std::make_shared<ConstraintShift>();
        if (!shift) {
          raised->times = problem_.grid;
          raised->values.setConstant(set.count(), static_cast<int>(problem_.grid.size()), options_.barrier_final_margin);
        }
        if (stiffened && result.status == SolverStatus::kLineSearchFailed) {
          delta *= 2.0;
          raised->values *= 4.0;
          may_stiffen = stiffened = false;
        } else {
          stiffened = may_stiffen && shift && violation > 0.25 * last_violation;
          if (stiffened) {
            delta *= 0.5;
            raised->values *= 0.25;
          }
        }
        last_violation = violation;
        updateShift(model, set, iterate.x, iterate.u, options_.barrier_final_margin, *raised);
        shift = std::move(raised);
      }
    }
    if (!result.constraint_report.feasible() && least_violating &&
        least_violating->constraint_report.least_margin > result.constraint_report.least_margin) {
      const SolverStatus status = result.status;
      result = std::move(*least_violating);
      result.status = status;
      result.message = "the result of barrier phase " + std::to_string(result.barrier_phases) +
                       ", which violates its constraints least (" + result.message + ")";
    }
  }
  if (result.status == SolverStatus::kConstraintsViolated)
    result.message = "a constraint is not met: " + describeViolation(model, set, result.constraint_report) +
                     " (the result is the best admissible trajectory; " + result.message + ")";
  else if (!result.constraint_report.feasible())
    result.message += "; a constraint is not met: " + describeViolation(model, set, result.constraint_report);
  result.history = std::move(history);
  result.iterations = iterations;
  result.initial_guess = initial_guess;
  result.initial_guess_failure = initial_failure;
  result.wall_time_s = elapsed();
  return result;
}

}  // namespace marionette_morph
