#include "marionette_morph/pronto/solver.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <future>
#include <limits>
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
}  // namespace

SolverResult ProntoSolver::solve(const TrajectoryPair& initial, const IterationCallback& callback,
                                 const std::atomic<bool>* cancel) {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };
  CvodesIntegrator integrator, side_integrator;
  SolverResult result;
  // Sampled inputs (linear between samples, the feedback one sample late) cost a little
  // more than the continuous ones (the 10 s puppet: 1.5 %, its 0-0.5 s window: 4 %); a
  // result above this multiple of the optimizer's cost means the output regulator did not
  // hold the sampled inputs near the iterate, and the continuous inputs are kept.
  constexpr double kMaxResampledCostRatio = 1.5;
  const char* const kPromptStop = " (prompt stop: the inputs are the optimizer's continuous ones, not resampled)";
  auto within_tolerance = [&](double descent) {
    return std::abs(descent) <= options_.tolerance * std::max(result.cost, 1e-300);
  };
  // The linearization about result.trajectory (reset when the iterate moves) and the
  // regulator in use (built about it, or kept from an earlier iterate: any stabilizing
  // gain serves): the final resampling reuses them (the regulator if the output
  // regulator's weights are the same).
  std::optional<LocalModel> linearized;
  std::optional<FeedbackGain> regulated;
  double regulator_cost = 0.0;  // of the iterate `regulated` was built about
  std::string retry_note;       // for an iteration repeated with a new regulator
  std::string initial_note;     // why string tracking was not the first iterate
  auto finish = [&](SolverStatus status, const std::string& message) {
    result.status = status;
    result.message = message + initial_note;
    result.continuous_cost = result.cost;
    if (status == SolverStatus::kCancelled && !result.trajectory.x.empty()) {
      result.message += kPromptStop;
    } else if (!result.trajectory.x.empty()) {
      // Report with inputs linear between the samples, as the results are read.
      SolverOptions output = options_;
      output.regulator_state_scale = options_.output_regulator_state_scale;
      output.regulator_input_scale = options_.output_regulator_input_scale;
      if (!linearized) linearized.emplace(problem_, result.trajectory, options_.threads, options_.linearization_spacing);
      LocalModel& local = *linearized;
      const bool same_regulator = regulated && output.regulator_state_scale == options_.regulator_state_scale &&
                                  output.regulator_input_scale == options_.regulator_input_scale;
      FeedbackGain own_gain;
      LqOutcome lq;
      lq.ok = true;
      // Cancellable too: a cancel here returns the continuous iterate at once.
      if (!same_regulator) lq = solveRegulator(local, output, integrator, own_gain, cancel);
      const FeedbackGain& gain = same_regulator ? *regulated : own_gain;
      ProjectionOutcome sampled;
      if (lq.ok) sampled = projectOntoSampledInputs(problem_, result.trajectory, gain, options_, integrator, cancel);
      if (lq.cancelled || sampled.cancelled) {
        result.status = SolverStatus::kCancelled;
        result.message = "cancelled while resampling the result (" + message + ")" + kPromptStop;
      } else if (lq.ok && sampled.ok && sampled.cost <= kMaxResampledCostRatio * result.cost) {
        result.trajectory = std::move(sampled.trajectory);
        result.cost = sampled.cost;
      } else {
        char drift[160] = "";
        if (lq.ok && sampled.ok)
          std::snprintf(drift, sizeof drift,
                        "the sampled-input projection drifted from the iterate: cost %.6g against the optimizer's %.6g",
                        sampled.cost, result.cost);
        result.message += " (inputs not resampled: " + (!lq.ok ? lq.message : !sampled.ok ? sampled.message : drift) + ")";
      }
    }
    result.wall_time_s = elapsed();
    return result;
  };

  ProjectionOutcome current;
  if (options_.initial_guess == "string_tracking") {
    current = projectStringTracking(problem_, options_.string_tracking_bandwidth, options_, integrator, cancel);
    if (current.cancelled) return finish(SolverStatus::kCancelled, "cancelled before the first iterate");
    if (current.ok) result.initial_guess = "string_tracking";
    else {
      result.initial_guess_failure = current.message;
      initial_note = " (initial guess: the given curve; " + current.message + ")";
    }
  }
  if (result.initial_guess.empty()) {
    const Curve initial_curve{&initial.x, &initial.u};
    current = project(problem_, initial_curve, nullptr, options_, integrator, cancel);
    result.initial_guess = "given";
  }
  if (!current.ok) {
    if (current.cancelled) return finish(SolverStatus::kCancelled, "cancelled before the first iterate");
    return finish(SolverStatus::kFailed, "the initial trajectory cannot be simulated: " + current.message);
  }
  result.trajectory = current.trajectory;
  result.cost = current.cost;

  // Far from the optimum the steepest direction's LQ solves step up to the far knot
  // spacing (their coefficients are cubic between those knots) at a looser tolerance.
  SolverOptions far_options = options_;
  far_options.riccati_integration.relative_tolerance *= options_.far_riccati_tolerance_scale;
  far_options.riccati_integration.max_step =
      std::max(options_.riccati_integration.max_step, options_.far_linearization_spacing);
  int newton_not_before = 0, newton_wait = 1;
  long steepest_riccati_steps = 0;  // of the last steepest-descent Riccati (Newton's budget)
  double newton_retry_below = std::numeric_limits<double>::infinity();
  // The relative tolerance result.cost was integrated at: an accepted trial's (looser far
  // from the optimum), or the state tolerance.
  double iterate_tolerance = options_.state_integration.relative_tolerance;
  // The feedback gain of the last fresh Newton direction, if it took a full step in the
  // quadratic phase (SolverOptions::newton_gain_reuse_ratio): for the next iteration only.
  std::optional<CubicSpline> kept_newton_gain;
  for (int iteration = 0;; ++iteration) {
    IterationReport report;
    report.iteration = iteration;
    report.cost = result.cost;
    auto emit = [&] {
      report.elapsed_s = elapsed();
      result.history.push_back(report);
      if (callback) callback(report);
    };
    auto cancelled = [&] { return cancel && cancel->load(); };
    if (cancelled()) return finish(SolverStatus::kCancelled, "cancelled");

    // 1. Linearization and regulator about the current iterate.
    auto phase_start = Clock::now();
    auto lap = [&] {
      const auto now = Clock::now();
      const double s = std::chrono::duration<double>(now - phase_start).count();
      phase_start = now;
      return s;
    };
    const bool newton_ready = !result.history.empty() && (result.history.back().step == 1.0 ||
                                                          result.history.back().method == DescentMethod::kNewton);
    // After a failed attempt: wait, and try again only once Dh.zeta has come down.
    const bool newton_due = iteration >= newton_not_before &&
                            (result.history.empty() || std::abs(result.history.back().descent) < newton_retry_below);
    // Newton near the optimum: |Dh.zeta| falls quadratically, |D(k+1)| ~ C |D(k)|^2, with
    // C from the last two Newton iterations. When that predicts convergence with a margin
    // of ten, convergence is checked first with the (2-3x cheaper) steepest direction: the
    // same criterion in the Gauss-Newton metric. If that is not met (the metrics differ,
    // and near the cost's resolution both are noisy: on the puppet's 1.0-1.5 s window the
    // steepest |Dh.zeta| was 1.5e-3 where Newton had predicted 9e-5 and then measured
    // 7.6e-4, within the tolerance), the Newton direction is computed after all.
    double predicted_descent = -1.0;
    if (result.history.size() >= 2) {
      const IterationReport& last = result.history.back();
      const IterationReport& before = result.history[result.history.size() - 2];
      if (last.method == DescentMethod::kNewton && before.method == DescentMethod::kNewton && last.step == 1.0 &&
          before.descent != 0.0)
        predicted_descent = std::abs(last.descent) / (before.descent * before.descent) * last.descent * last.descent;
    }
    // Near enough the optimum that the Newton model can be positive definite: the last
    // |Dh.zeta| (a steepest one: twice the decrease its model promised) a small part of h.
    const bool newton_near = !result.history.empty() &&
                             std::abs(result.history.back().descent) < options_.newton_start_descent * std::abs(result.cost);
    const bool newton_allowed = iteration >= options_.steepest_iterations && newton_ready && newton_due && newton_near;
    const bool check_by_steepest = newton_allowed && predicted_descent >= 0.0 &&
                                   predicted_descent <= 0.1 * options_.tolerance * std::abs(result.cost);
    bool try_newton = newton_allowed && !check_by_steepest;
    if (check_by_steepest) {
      char text[160];
      std::snprintf(text, sizeof text, "convergence checked by steepest descent (Newton predicted |Dh.zeta| %.2g)",
                    predicted_descent);
      report.note = text;
    }
    // Far from the optimum (the last |Dh.zeta| at least newton_start_descent h: steepest
    // descent only) the linearization's interpolation error does not matter: coarser
    // knots, and the far options for the steepest direction. Nearer, and for every Newton
    // direction and convergence check, the fine ones.
    // (Kept only when the iteration is repeated with a new regulator: the same iterate.)
    const bool far_out = !newton_near;
    const double spacing = far_out ? std::max(options_.linearization_spacing, options_.far_linearization_spacing)
                                   : options_.linearization_spacing;
    LocalModel& local =
        linearized ? *linearized : linearized.emplace(problem_, result.trajectory, options_.threads, spacing);
    report.linearization_spacing = local.spacing();
    const SolverOptions& steepest_options = far_out ? far_options : options_;
    report.linearization_s = lap();
    // A steepest-descent direction does not need the regulator: on two threads it is
    // computed beside it, on copies of the problem and iterate (per-object caches).
    DescentDirection steepest;
    LqOutcome steepest_lq;
    std::exception_ptr side_failure;
    std::thread side;
    MorphProblem side_problem;
    TrajectoryPair side_iterate;
    if (!try_newton && options_.threads >= 2) {
      side_problem = problem_;
      side_problem.desired = std::make_shared<DesiredTrajectory>(*problem_.desired);
      side_iterate = result.trajectory;
      side = std::thread([&, side_local = LocalModel(local, side_problem, side_iterate)]() mutable {
        try {
          steepest_lq = solveDescent(side_local, false, steepest_options, side_integrator, steepest, cancel);
        } catch (...) {
          side_failure = std::current_exception();
        }
      });
    }
    const bool reuse_regulator = regulated.has_value();
    report.regulator_kept = reuse_regulator;
    appendNote(report, retry_note);
    const std::string carried_note = retry_note;  // passed on if this iteration is repeated too
    retry_note.clear();
    FeedbackGain& regulator = reuse_regulator ? *regulated : regulated.emplace();
    LqOutcome lq;
    lq.ok = true;
    if (!reuse_regulator) lq = solveRegulator(local, options_, integrator, regulator, cancel);
    if (side.joinable()) side.join();
    if (side_failure) std::rethrow_exception(side_failure);
    if (!lq.ok) {
      regulated.reset();
      if (lq.cancelled) return finish(SolverStatus::kCancelled, "cancelled");
      return finish(SolverStatus::kFailed, lq.message);
    }

    report.regulator_s = lap();
    // 2. Descent direction: Newton when allowed, with fall-back.
    DescentDirection direction;
    bool have_direction = false;
    CubicSpline newton_gains;  // of a fresh Newton direction, for the next iteration
    // A descent direction, or at the optimum one whose Dh.zeta within the tolerance has
    // either sign (its round-off): that is convergence, not a failed direction.
    auto usable = [&](const LqOutcome& outcome) {
      return outcome.ok && (direction.descent < 0.0 || within_tolerance(direction.descent));
    };
    // The steepest direction, computed here unless the side thread has.
    const bool steepest_on_side = !side_iterate.x.empty();
    auto solveSteepest = [&] {
      if (!steepest_on_side) steepest_lq = solveDescent(local, false, steepest_options, integrator, steepest, cancel);
    };
    if (check_by_steepest) {
      solveSteepest();
      if (steepest_lq.ok && !within_tolerance(steepest.descent)) {
        try_newton = true;  // keep `steepest` for a fall-back
        char text[160];
        std::snprintf(text, sizeof text, "; not met (steepest |Dh.zeta| %.2g): Newton", std::abs(steepest.descent));
        report.note += text;
      }
    }
    // Simplified Newton: after a full Newton step in the quadratic phase the previous
    // direction's feedback gain still fits (the iterate moved little), so only the affine
    // term is solved about the new iterate (SolverOptions::newton_gain_reuse_ratio); if
    // that is not a descent direction, a fresh Newton one is computed.
    if (try_newton && kept_newton_gain) {
      lq = solveDescentWithGain(local, *kept_newton_gain, options_, integrator, direction, cancel);
      if (lq.cancelled) return finish(SolverStatus::kCancelled, "cancelled");
      // Its step contracts |Dh.zeta| less than a fresh Newton step: used only where it
      // promises to be the last one (SolverOptions::newton_gain_reuse_within).
      const bool last_step =
          std::abs(direction.descent) <= options_.newton_gain_reuse_within * options_.tolerance * std::abs(result.cost);
      if (usable(lq) && last_step) {
        have_direction = report.newton_gain_kept = true;
        report.method = DescentMethod::kNewton;
        appendNote(report, "Newton with the last iteration's feedback gain");
      } else if (!usable(lq)) {
        appendNote(report, lq.ok ? "the last Newton gain kept gave no descent direction: a fresh one"
                                 : lq.message + ": a fresh Newton direction");
      } else {
        char text[200];
        std::snprintf(text, sizeof text, "the last Newton gain kept: |Dh.zeta| %.2g, more than %g x the tolerance: a fresh one",
                      std::abs(direction.descent), options_.newton_gain_reuse_within);
        appendNote(report, text);
      }
    }
    kept_newton_gain.reset();
    if (try_newton && !have_direction) {
      DenseTrajectory costate;
      lq = solveCostate(local, regulator, options_, integrator, costate, cancel);
      if (lq.ok) {
        local.tabulateNewtonTerms(costate, options_.newton_table_spacing, options_.threads);
        lq = solveDescent(local, true, options_, integrator, direction, cancel,
                          static_cast<long>(options_.newton_riccati_step_factor * steepest_riccati_steps),
                          &newton_gains);
      }
      if (lq.cancelled) return finish(SolverStatus::kCancelled, "cancelled");
      if (usable(lq)) {
        have_direction = true;
        report.method = DescentMethod::kNewton;
      } else {
        appendNote(report, lq.ok ? "Newton direction was not a descent direction" : lq.message);
        // A failed attempt costs a Riccati solve: wait 1, 2, 4, ... iterations, and until
        // |Dh.zeta| is below 0.3 of what it was (the Newton model is not positive
        // definite this far out).
        newton_not_before = iteration + 1 + newton_wait;
        newton_wait *= 2;
        newton_retry_below = 0.3 * std::abs(result.history.back().descent);
      }
    }
    if (!have_direction) {
      if (!check_by_steepest) solveSteepest();
      lq = steepest_lq;
      direction = std::move(steepest);
      if (!lq.ok) {
        if (lq.cancelled) return finish(SolverStatus::kCancelled, "cancelled");
        return finish(SolverStatus::kFailed, lq.message);
      }
      // Newton's budget is in steps of a Riccati at the fine settings: a far one takes
      // about half as many (the arm's iteration 0, the same iterate: 624 against 1247;
      // its iteration 8 with and without the far settings: 997 against 1907); by its own
      // count the arm's first Newton Riccati (2113 steps) would have had 1.4x its steps,
      // not the 3x meant.
      steepest_riccati_steps = lq.riccati_steps * (far_out ? 2 : 1);
      report.method = DescentMethod::kSteepest;
    }
    report.descent = direction.descent;
    report.direction_s = lap();

    // 3. Stopping criteria.
    if (within_tolerance(direction.descent)) {
      emit();
      return finish(SolverStatus::kConverged, "converged: |Dh.zeta| = " + std::to_string(std::abs(direction.descent)) +
                                                  " <= tolerance * cost");
    }
    // The cost's integration noise: about the projections' relative tolerance times h.
    const double cost_noise = options_.state_integration.relative_tolerance * std::abs(result.cost);
    if (direction.descent >= 0.0) {
      // A steepest Dh.zeta is -zeta' W zeta < 0 in exact arithmetic: a non-negative one
      // at the level of the cost's integration error is the derivative's own resolution.
      emit();
      if (direction.descent <= 10.0 * cost_noise) {
        char text[200];
        std::snprintf(text, sizeof text,
                      "converged to the derivative's resolution: the steepest Dh.zeta is %.3g, at the cost's "
                      "integration error (tolerance * cost = %.3g)",
                      direction.descent, options_.tolerance * result.cost);
        return finish(SolverStatus::kConverged, text);
      }
      return finish(SolverStatus::kFailed, "no descent direction (Dh.zeta = " + std::to_string(direction.descent) + ")");
    }
    if (iteration >= options_.max_iterations) {
      emit();
      return finish(SolverStatus::kIterationLimit, "stopped at the iteration limit (" +
                                                       std::to_string(options_.max_iterations) + ")");
    }

    // 4. Armijo search along the projected curve. On two threads the trials go in
    // pairs (gamma, beta gamma) side by side, the second on copies of everything it
    // reads (per-object caches); the first acceptable trial in the serial order wins,
    // so the result does not depend on the thread count.
    // Near the optimum the decrease a trial must show falls to the cost's integration
    // noise (about the state tolerance times the cost): trials below it are pointless.
    bool accepted = false;
    double gamma = 1.0;
    if (report.method == DescentMethod::kSteepest && !result.history.empty() && result.history.back().step > 0.0)
      gamma = std::min(1.0, result.history.back().step / options_.armijo_beta);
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
                            std::max(std::abs(result.cost), 1e-300),
                        tight, std::max(options_.loosest_trial_tolerance, tight));
    };
    auto trial_options = [&](double g) {
      SolverOptions o = options_;
      o.state_integration.relative_tolerance = trial_tolerance(g);
      return o;
    };
    std::optional<TrialCopies> copies;
    if (options_.threads >= 2 && options_.max_line_search_trials >= 2)
      copies.emplace(problem_, result.trajectory, direction, regulator);
    auto judge = [&](ProjectionOutcome& candidate, double g, int trial) {
      report.line_search_trials = trial + 1;
      if (std::getenv("MORPH_DEBUG_LINE_SEARCH"))
        std::fprintf(stderr, "  trial gamma %.4g: %s %.10g\n", g, candidate.ok ? "cost" : candidate.message.c_str(),
                     candidate.cost);
      if (!candidate.ok) {
        last_failure = candidate.message;
        return false;
      }
      const double curvature = report.method == DescentMethod::kNewton ? 0.5 * g * g : 0.0;
      trial_implied_cost = candidate.cost - direction.descent * (g - curvature);
      if (candidate.cost > result.cost + options_.armijo_alpha * g * direction.descent) return false;
      current = std::move(candidate);
      gamma = g;
      report.trial_tolerance = trial_tolerance(g);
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
    const double noise_limit = std::max(1e-3 * std::abs(result.cost), 10.0 * cost_noise);
    // With a kept regulator only the first kept_regulator_trials trials: a kept one that
    // does not pass them is likelier stale than the step too long (SolverOptions).
    const int trial_limit =
        reuse_regulator ? std::min(options_.max_line_search_trials, options_.kept_regulator_trials)
                        : options_.max_line_search_trials;
    int trial = 0;  // trials made
    while (trial < trial_limit && !accepted) {
      if (below_noise(gamma)) {
        const Curve here{&result.trajectory.x, &result.trajectory.u};
        ProjectionOutcome base = project(problem_, here, &regulator, options_, integrator, cancel);
        if (base.cancelled) {
          emit();
          return finish(SolverStatus::kCancelled, "cancelled");
        }
        if (base.ok) {
          resolution = std::max(std::abs(base.cost - result.cost), trial_deviation(result.cost));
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
          return project(copies->problem, curve, &copies->gain, trial_options(second_gamma), side_integrator, &stop_second);
        });
      const Curve curve{&result.trajectory.x, &result.trajectory.u, &direction.z, &direction.v, gamma};
      ProjectionOutcome first = project(problem_, curve, &regulator, trial_options(gamma), integrator, cancel);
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
        return finish(SolverStatus::kCancelled, "cancelled");
      }
      accepted = first_accepted || (paired && judge(second_outcome, second_gamma, trial + 1));
      if (!accepted) gamma = paired ? second_gamma * options_.armijo_beta : second_gamma;
      trial += paired ? 2 : 1;
    }
    if (!accepted && reuse_regulator) {
      // Not judged with a kept regulator: the iteration again, with a new one.
      regulated.reset();
      retry_note = "no step was accepted with the kept regulator in " + std::to_string(trial) +
                   (trial == 1 ? " trial" : " trials") + ": again with a new one";
      --iteration;
      continue;
    }
    if (!accepted && resolution > noise_limit) {
      char text[400];
      std::snprintf(text, sizeof text,
                    "the Armijo search found no acceptable step: the projection with this iteration's regulator "
                    "does not reproduce the iterate (re-projected cost %.6g, the iterate's %.6g; trials at small "
                    "steps deviate from the local model by %.3g): its feedback does not stabilize the iterate "
                    "(see the regulator options)",
                    base_projection->cost, result.cost, trial_deviation(result.cost));
      appendNote(report, text);
      emit();
      return finish(SolverStatus::kLineSearchFailed, text);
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
    const bool tight_iterate = iterate_tolerance <= options_.state_integration.relative_tolerance;
    if (!accepted && !tight_iterate && base_projection &&
        trial_deviation(base_projection->cost) < 0.5 * std::abs(direction.descent)) {
      char text[300];
      std::snprintf(text, sizeof text,
                    "the iterate re-evaluated: its cost %.10g came from a trial at relative tolerance %.2g, at the "
                    "state tolerance it is %.10g, and no step passed against it: the iteration again",
                    result.cost, iterate_tolerance, base_projection->cost);
      retry_note = carried_note.empty() ? text : carried_note + "; " + text;
      linearized.reset();  // it refers to the iterate being replaced
      result.trajectory = std::move(base_projection->trajectory);
      result.cost = base_projection->cost;
      iterate_tolerance = options_.state_integration.relative_tolerance;
      --iteration;
      continue;
    }
    if (!accepted && resolution >= 0.5 * std::abs(direction.descent)) {
      char text[200];
      std::snprintf(text, sizeof text,
                    "converged to the cost's resolution: |Dh.zeta| = %.3g promises less than the cost's evaluation "
                    "noise %.3g (tolerance * cost = %.3g)",
                    std::abs(direction.descent), resolution, options_.tolerance * result.cost);
      appendNote(report, text);
      emit();
      return finish(SolverStatus::kConverged, text);
    }
    if (!accepted) {
      emit();
      return finish(SolverStatus::kLineSearchFailed,
                    "the Armijo search found no acceptable step" +
                        (last_failure.empty() ? std::string(below_noise(gamma) ? " above the cost's integration noise" : "")
                                              : " (" + last_failure + ")"));
    }
    report.step = gamma;
    report.line_search_s = lap();
    // A full fresh Newton step in the quadratic phase: its gain serves the next direction.
    const bool fresh_newton = report.method == DescentMethod::kNewton && !report.newton_gain_kept;
    if (fresh_newton && gamma == 1.0 && !result.history.empty() &&
        std::abs(direction.descent) < options_.newton_gain_reuse_ratio * std::abs(result.history.back().descent))
      kept_newton_gain = std::move(newton_gains);
    emit();
    linearized.reset();  // it refers to the iterate being replaced
    // Full steps that lowered the cost by little since the regulator was built moved
    // the iterate little: it still holds the next one
    // (SolverOptions::regulator_reuse_decrease).
    if (!reuse_regulator) regulator_cost = result.cost;
    const bool keep_regulator = gamma == 1.0 &&
                                regulator_cost - current.cost < options_.regulator_reuse_decrease * std::abs(current.cost);
    if (!keep_regulator) regulated.reset();
    result.trajectory = std::move(current.trajectory);
    result.cost = current.cost;
    iterate_tolerance = report.trial_tolerance;
    result.iterations = iteration + 1;
  }
}

}  // namespace marionette_morph
