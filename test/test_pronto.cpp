// The optimizer's claims, each with a test that could catch it lying: descent
// derivatives, admissibility of every iterate, monotone cost under Armijo, the
// regulator's stabilization, convergence of the waving morph and cancellation.
#include <gtest/gtest.h>

#include <yaml-cpp/yaml.h>

#include <functional>
#include <limits>
#include <random>
#include <thread>

#include "marionette_morph/core/paper_arm.hpp"
#include "marionette_morph/pronto/lq_solvers.hpp"
#include "marionette_morph/pronto/projection.hpp"
#include "marionette_morph/pronto/solver.hpp"
#include "test_helpers.hpp"

namespace marionette_morph {
namespace {

using testing::WavingMorph;

/// x' = f(x, u) with u linear between two samples: the re-integration oracle.
class OpenLoop : public OdeSystem {
 public:
  OpenLoop(const Model& m, double t0, double t1, Vector u0, Vector u1)
      : m_(m), data_(m), t0_(t0), t1_(t1), u0_(std::move(u0)), u1_(std::move(u1)) {}
  int dimension() const override { return m_.numState(); }
  bool rhs(double t, const Vector& x, Vector& xdot) override {
    const double s = (t - t0_) / (t1_ - t0_);
    computeDynamics(m_, data_, x, (1 - s) * u0_ + s * u1_);
    xdot = data_.xdot;
    return true;
  }

 private:
  const Model& m_;
  ModelData data_;
  double t0_, t1_;
  Vector u0_, u1_;
};

/// The waving morph, solved once for all tests that read its result.
class WavingResult : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    waving_ = new WavingMorph;
    ProntoSolver solver(waving_->problem, waving_->config.options);
    reports_ = new std::vector<IterationReport>;
    result_ = new SolverResult(solver.solve(waving_->initial, [](const IterationReport& r) { reports_->push_back(r); }));
    samples_ = new SampledResult(sampleResult(waving_->problem, result_->trajectory));
  }
  static void TearDownTestSuite() {
    delete samples_;
    delete result_;
    delete reports_;
    delete waving_;
  }
  /// The waving morph's iteration 0 with `options` changed as given, from string tracking.
  static SolverResult firstIterationFromStringTracking(SolverOptions options) {
    options.initial_guess = "string_tracking";
    options.max_iterations = 0;
    return ProntoSolver(waving_->problem, options).solve(waving_->initial);
  }
  /// r started from the given curve, as the benchmark's run did.
  static void expectTheGivenStart(const SolverResult& r) {
    EXPECT_EQ(r.initial_guess, "given");
    ASSERT_FALSE(r.history.empty());
    EXPECT_NEAR(r.history.front().cost, result_->history.front().cost, 1e-6 * result_->history.front().cost);
  }
  static WavingMorph* waving_;
  static SolverResult* result_;
  static SampledResult* samples_;
  static std::vector<IterationReport>* reports_;
};
WavingMorph* WavingResult::waving_ = nullptr;
SolverResult* WavingResult::result_ = nullptr;
SampledResult* WavingResult::samples_ = nullptr;
std::vector<IterationReport>* WavingResult::reports_ = nullptr;

TEST_F(WavingResult, ConvergesWithinFifteenIterationsToTheReferenceCost) {
  ASSERT_EQ(result_->status, SolverStatus::kConverged) << result_->message;
  EXPECT_LE(result_->iterations, 15);
  const IterationReport& last = result_->history.back();
  EXPECT_LE(std::abs(last.descent), 1e-6 * last.cost);
  EXPECT_LT(result_->cost, 39.7);  // Crocoddyl FDDP's cost on this problem: 39.7
  std::printf("cost %.6f (continuous inputs %.6f)\n", result_->cost, result_->continuous_cost);
  EXPECT_GT(result_->cost, 30.0);  // the string cannot track everything
}

TEST_F(WavingResult, CostFallsEveryIterationAndEachStepPassesArmijo) {
  const auto& h = result_->history;
  ASSERT_GE(h.size(), 2u);
  for (size_t k = 0; k + 1 < h.size(); ++k) {
    EXPECT_LT(h[k + 1].cost, h[k].cost) << "iteration " << k;
    EXPECT_LE(h[k + 1].cost, h[k].cost + waving_->config.options.armijo_alpha * h[k].step * h[k].descent + 1e-12)
        << "iteration " << k;
    EXPECT_LT(h[k].descent, 0.0);
  }
  // The reported trajectory (inputs linear between samples) costs about the same.
  EXPECT_NEAR(result_->cost, result_->continuous_cost, 1e-3 * result_->continuous_cost);
  // The callback saw every iteration.
  ASSERT_EQ(reports_->size(), h.size());
  for (size_t k = 0; k < h.size(); ++k) EXPECT_EQ((*reports_)[k].cost, h[k].cost);
}

TEST_F(WavingResult, NewtonPhaseConvergesFast) {
  const auto& h = result_->history;
  std::vector<double> newton;
  for (const IterationReport& r : h)
    if (r.method == DescentMethod::kNewton) newton.push_back(std::abs(r.descent));
  ASSERT_GE(newton.size(), 3u);
  EXPECT_EQ(h.front().method, DescentMethod::kSteepest);
  // Superlinear: each Newton decrement at most a tenth of the one before, at the end.
  for (size_t k = newton.size() - 3; k + 1 < newton.size(); ++k) EXPECT_LT(newton[k + 1], 0.1 * newton[k]);
}

TEST_F(WavingResult, ConvergenceThatNewtonPredictsIsCheckedByTheCheaperSteepestDirection) {
  // After two Newton iterations, the last with a full step, |Dh.zeta| ~ C |Dh.zeta|^2
  // predicts the next one; below a tenth of the tolerance, the final check is a steepest
  // direction, and its Dh.zeta (measured, not predicted) meets the tolerance.
  const auto& h = result_->history;
  ASSERT_GE(h.size(), 3u);
  const IterationReport &check = h.back(), &last = h[h.size() - 2], &before = h[h.size() - 3];
  EXPECT_EQ(check.method, DescentMethod::kSteepest);
  EXPECT_NE(check.note.find("convergence checked by steepest descent"), std::string::npos) << check.note;
  EXPECT_EQ(last.method, DescentMethod::kNewton);
  EXPECT_EQ(last.step, 1.0);
  EXPECT_EQ(before.method, DescentMethod::kNewton);
  EXPECT_LE(std::abs(check.descent), waving_->config.options.tolerance * check.cost);
  // Every other iteration after the first Newton one is Newton.
  bool newton_seen = false;
  for (size_t k = 0; k + 1 < h.size(); ++k) {
    if (newton_seen) {
      EXPECT_EQ(h[k].method, DescentMethod::kNewton) << "iteration " << k;
    }
    newton_seen = newton_seen || h[k].method == DescentMethod::kNewton;
  }
}

TEST_F(WavingResult, TrialsAreLooseFarOutAndTightAtTheOptimumWithTheSameResult) {
  // The line-search projections integrate at a tolerance in proportion to the decrease
  // they must resolve: loose in the steepest phase, the state tolerance at the end.
  const SolverOptions& o = waving_->config.options;
  const auto& h = result_->history;
  ASSERT_GE(h.size(), 3u);
  const double tight = o.state_integration.relative_tolerance;
  EXPECT_GT(h.front().trial_tolerance, 10 * tight);
  EXPECT_DOUBLE_EQ(h[h.size() - 2].trial_tolerance, tight);  // the last accepted step
  for (const IterationReport& r : h) {
    if (r.step > 0) {
      EXPECT_LE(r.trial_tolerance, o.loosest_trial_tolerance) << "iteration " << r.iteration;
    }
  }
  // The same optimum as with every trial at the state tolerance, in the same number of
  // iterations or fewer. Each converged cost is above the optimum by up to about the
  // tolerance times the cost (|Dh.zeta| / 2 for a Newton step, plus the cost's
  // integration noise), on either side of the other: two such runs agree to twice it.
  SolverOptions all_tight = o;
  all_tight.trial_tolerance_factor = 0.0;
  const SolverResult reference = ProntoSolver(waving_->problem, all_tight).solve(waving_->initial);
  ASSERT_EQ(reference.status, SolverStatus::kConverged) << reference.message;
  for (const IterationReport& r : reference.history) {
    if (r.step > 0) {
      EXPECT_DOUBLE_EQ(r.trial_tolerance, tight);
    }
  }
  EXPECT_NEAR(result_->cost, reference.cost, 2.0 * o.tolerance * reference.cost);
  EXPECT_LE(result_->iterations, reference.iterations);
  std::printf("cost %.9f with loose early trials, %.9f with all trials tight\n", result_->cost, reference.cost);
}

TEST_F(WavingResult, LoopClosureStaysAtRoundOff) { EXPECT_LT(samples_->max_loop_residual, 1e-9); }

TEST(Report, StringLeverageIsTheLoopClosuresGradientInTheJoints) {
  // The arm held still with its string vertical above the tip: |d phi / d q_dyn| =
  // sqrt(2) l2 sin(elbow) at shoulder 0; near the straight arm it vanishes.
  WavingMorph w;
  const double l1 = 0.15, l2 = 0.15, h = 0.45;
  for (const double elbow : {0.5, 0.01}) {
    Vector x = Vector::Zero(8);
    x << 0.0, elbow, l2 * std::sin(elbow), h + l1 + l2 * std::cos(elbow), 0, 0, 0, 0;
    const TrajectoryPair still = constantTrajectory(w.problem.start_time, w.problem.end_time, x, Vector::Zero(2));
    const SampledResult s = sampleResult(w.problem, still);
    ASSERT_EQ(s.min_string_leverage.size(), 1);
    EXPECT_NEAR(s.min_string_leverage[0], std::sqrt(2.0) * l2 * std::sin(elbow), 1e-9) << "elbow " << elbow;
  }
}

TEST_F(WavingResult, TheWavingStringKeepsItsLeverage) {
  // Its least leverage is the rest pose's (elbow 0.5, at the start), far from zero.
  EXPECT_NEAR(samples_->min_string_leverage[0], std::sqrt(2.0) * 0.15 * std::sin(0.5), 1e-6);
  EXPECT_NEAR(samples_->min_string_leverage_time[0], 0.0, 1e-9);
}

TEST_F(WavingResult, ReintegratingBetweenSamplesLandsOnTheNextSample) {
  const Model& m = *waving_->problem.model;
  CvodesIntegrator integrator;
  IntegratorSettings tight{1e-11, 1e-13, 0.01, 1e6, 1e6};
  double worst = 0.0;
  for (size_t k = 0; k + 1 < samples_->times.size(); ++k) {
    OpenLoop sys(m, samples_->times[k], samples_->times[k + 1], samples_->inputs.row(k).transpose(),
                 samples_->inputs.row(k + 1).transpose());
    const IntegrationOutcome out = integrator.integrate(sys, samples_->times[k], samples_->times[k + 1],
                                                        samples_->states.row(k).transpose(), {}, tight);
    ASSERT_TRUE(out.ok()) << out.message;
    const double e = (out.final_state - samples_->states.row(k + 1).transpose()).lpNorm<Eigen::Infinity>();
    worst = std::max(worst, e);
  }
  EXPECT_LT(worst, 1e-5);
  std::printf("worst re-integration error over one sample: %.3e\n", worst);
}

TEST_F(WavingResult, AResamplingThatFailsWithExplicitStepsSaysHowToSwitchToBdf) {
  // The result's resampling runs explicit Runge-Kutta steps; one that cannot finish (here
  // a budget of 50 steps, as a stiff model would exhaust it) names the option for BDF.
  SolverOptions options = waving_->config.options;
  options.output_integration.max_steps = 50;
  CvodesIntegrator integrator;
  LocalModel local(waving_->problem, result_->trajectory, 1, options.linearization_spacing);
  FeedbackGain gain;
  ASSERT_TRUE(solveRegulator(local, options, integrator, gain, nullptr).ok);
  const ProjectionOutcome out = projectOntoSampledInputs(waving_->problem, result_->trajectory, gain, options, integrator);
  ASSERT_FALSE(out.ok);
  EXPECT_NE(out.message.find("more than 50 steps"), std::string::npos) << out.message;
  EXPECT_NE(out.message.find("explicit_runge_kutta: false"), std::string::npos) << out.message;
  options.output_integration.explicit_runge_kutta = false;
  options.output_integration.max_steps = 0;
  EXPECT_TRUE(projectOntoSampledInputs(waving_->problem, result_->trajectory, gain, options, integrator).ok);
}

TEST_F(WavingResult, JointsTrackTheSourceWhereTheStringCanAct) {
  // RMS errors of shoulder and elbow against the source (rad).
  EXPECT_LT(samples_->rms_position_error[0], 0.2);
  EXPECT_LT(samples_->rms_position_error[1], 0.2);
  std::printf("RMS tracking error: shoulder %.4f rad, elbow %.4f rad\n", samples_->rms_position_error[0],
              samples_->rms_position_error[1]);
}

/// Two solves of the waving morph that differ in their path reach the same optimum to
/// this fraction of the cost (10x the tolerance: see FarIterationEconomiesReachTheSameOptimum).
constexpr double kSameOptimum = 1e-5;

/// The package's options with tight integration tolerances: for checks whose oracle is
/// a finite difference of integrated costs (the production tolerances are looser).
SolverOptions tightOptions(SolverOptions options) {
  options.state_integration.relative_tolerance = 1e-10;
  options.state_integration.absolute_tolerance = 1e-12;
  options.state_integration.report_every_step = true;
  options.riccati_integration.relative_tolerance = 1e-9;
  options.riccati_integration.absolute_tolerance = 1e-11;
  options.direction_integration.relative_tolerance = 1e-9;
  options.direction_integration.absolute_tolerance = 1e-11;
  options.direction_integration.report_every_step = true;
  options.output_integration.report_every_step = true;
  return options;
}

TEST(Descent, DescentDerivativeMatchesFiniteDifferenceOfProjectedCost) {
  // BDF Riccati passes keep (P, r) for the forward pass; Adams ones (large systems) keep
  // only (Ko, vo), linear between steps: both directions must be what Dh.zeta says.
  for (const bool stiff : {true, false}) {
    WavingMorph w;
    SolverOptions options = tightOptions(w.config.options);
    options.riccati_integration.stiff = stiff;
    CvodesIntegrator integrator;
    const Curve initial{&w.initial.x, &w.initial.u};
    ProjectionOutcome base = project(w.problem, initial, nullptr, options, integrator, nullptr);
    ASSERT_TRUE(base.ok) << base.message;
    LocalModel local(w.problem, base.trajectory);
    FeedbackGain regulator;
    ASSERT_TRUE(solveRegulator(local, options, integrator, regulator, nullptr).ok);
    DescentDirection direction;
    ASSERT_TRUE(solveDescent(local, false, options, integrator, direction, nullptr).ok);
    ASSERT_LT(direction.descent, 0.0);
    const double gamma = 1e-4;
    const Curve curve{&base.trajectory.x, &base.trajectory.u, &direction.z, &direction.v, gamma};
    const ProjectionOutcome trial = project(w.problem, curve, &regulator, options, integrator, nullptr);
    ASSERT_TRUE(trial.ok);
    EXPECT_NEAR((trial.cost - base.cost) / gamma, direction.descent, 5e-3 * std::abs(direction.descent))
        << (stiff ? "BDF" : "Adams") << " Riccati pass";
  }
}

TEST(Projection, ProjectingAnAdmissibleTrajectoryReturnsIt) {
  // Exactly true in continuous time; numerically true to the integration tolerance when
  // every step is stored, and to the grid representation's accuracy (cubic Hermite at
  // 10 ms) with the production options, which store iterates at the grid only.
  WavingMorph w;
  struct Case {
    const char* name;
    SolverOptions options;
    double max_dx, max_du;
  };
  for (const Case& c : {Case{"every step, tight tolerances", tightOptions(w.config.options), 1e-5, 1e-4},
                        Case{"production options", w.config.options, 1e-4, 5e-4}}) {
    SolverOptions options = c.options;
    options.max_iterations = 1;  // one step away from rest: admissible and non-trivial
    ProntoSolver solver(w.problem, options);
    const SolverResult one = solver.solve(w.initial);
    ASSERT_EQ(one.iterations, 1) << one.message;
    CvodesIntegrator integrator;
    LocalModel local(w.problem, one.trajectory);
    FeedbackGain regulator;
    ASSERT_TRUE(solveRegulator(local, options, integrator, regulator, nullptr).ok);
    const Curve curve{&one.trajectory.x, &one.trajectory.u};
    const ProjectionOutcome again = project(w.problem, curve, &regulator, options, integrator, nullptr);
    ASSERT_TRUE(again.ok) << again.message;
    double dx = 0.0, du = 0.0;
    for (double t : w.problem.grid) {
      dx = std::max(dx, (again.trajectory.x(t) - one.trajectory.x(t)).lpNorm<Eigen::Infinity>());
      du = std::max(du, (again.trajectory.u(t) - one.trajectory.u(t)).lpNorm<Eigen::Infinity>());
    }
    std::printf("%s: re-projection moves x by %.2e, u by %.2e\n", c.name, dx, du);
    EXPECT_LT(dx, c.max_dx) << c.name;
    EXPECT_LT(du, c.max_du) << c.name;
    EXPECT_NEAR(again.cost, one.cost, 1e-5 * one.cost) << c.name;
  }
}

TEST(Projection, StringTrackingPutsTheStringsOnTheMapsMotionFromAnyStartAndLeavesTheJointsFree) {
  // From a start off the desired one (shoulder 0.3 rad, the string above the hook: an
  // admissible state 8 cm from the desired string variables), the kinematic variables
  // are double integrators of u = u_d + w^2 (q_d - q) + 2 w (q_d' - q'): critically
  // damped, their error decays like (1 + w t) e^(-w t), 5e-6 of the start's after 1.5 s
  // at w = 10 (measured: 8e-2 m at the start, 4e-5 m after 1 s).
  WavingMorph w;
  const Model& model = *w.problem.model;
  const int nq = model.numConfiguration(), nd = model.numDynamic();
  Vector x0 = w.problem.initial_state;
  Vector q = x0.head(nq);
  q[model.configurationIndex("shoulder")] = 0.3;
  placeStringsAboveHooks(model, q);
  x0.head(nq) = q;
  MorphProblem problem = w.problem;
  problem.initial_state = x0;
  const double bandwidth = 10.0;
  CvodesIntegrator integrator;
  const ProjectionOutcome tracked = projectStringTracking(problem, bandwidth, w.config.options, integrator);
  ASSERT_TRUE(tracked.ok) << tracked.message;
  Vector xd(model.numState()), ud(model.numInput());
  auto string_error = [&](double t) {
    problem.desired->evaluate(t, xd, ud);
    return (tracked.trajectory.x(t).segment(nd, nq - nd) - xd.segment(nd, nq - nd)).lpNorm<Eigen::Infinity>();
  };
  const double start_error = string_error(problem.start_time);
  ASSERT_GT(start_error, 0.01);
  double late_error = 0.0, loop_residual = 0.0, law_error = 0.0;
  for (double t : problem.grid) {
    const Vector x = tracked.trajectory.x(t), u = tracked.trajectory.u(t);
    loop_residual = std::max(loop_residual, constraintResidual(model, x.head(nq)).lpNorm<Eigen::Infinity>());
    if (t >= problem.start_time + 1.5) late_error = std::max(late_error, string_error(t));
    // The inputs are the law's: the joints' errors do not enter (no feedback on them).
    problem.desired->evaluate(t, xd, ud);
    const Vector law = ud + bandwidth * bandwidth * (xd.segment(nd, nq - nd) - x.segment(nd, nq - nd)) +
                       2.0 * bandwidth * (xd.segment(nq + nd, nq - nd) - x.segment(nq + nd, nq - nd));
    law_error = std::max(law_error, (u - law).lpNorm<Eigen::Infinity>() / std::max(1.0, law.lpNorm<Eigen::Infinity>()));
  }
  std::printf("string error %.3g m at the start, %.3g m after 1.5 s; law %.2e; loop residual %.2e m\n", start_error,
              late_error, law_error, loop_residual);
  EXPECT_LT(late_error, 1e-4 * start_error);
  EXPECT_LT(law_error, 1e-6);
  EXPECT_LT(loop_residual, 1e-9);
}

TEST(Newton, TermsAreTabulatedAlongTheIterate) {
  WavingMorph w;
  SolverOptions options = w.config.options;
  options.max_iterations = 3;  // a few steps away from rest: non-zero costate and terms
  ProntoSolver solver(w.problem, options);
  const SolverResult some = solver.solve(w.initial);
  CvodesIntegrator integrator;
  LocalModel local(w.problem, some.trajectory);
  FeedbackGain regulator;
  ASSERT_TRUE(solveRegulator(local, options, integrator, regulator, nullptr).ok);
  DenseTrajectory costate;
  ASSERT_TRUE(solveCostate(local, &regulator, options, integrator, costate, nullptr).ok);
  local.tabulateNewtonTerms(costate, 0.05, 2);
  const int table_size = 201;  // 10 s every 50 ms, both ends
  EXPECT_EQ(local.newtonTermsComputed(), 0);
  ModelData data(*w.problem.model);
  Matrix hxx, hxu;
  // Filled from T backward as asked: near T only the last few terms are computed.
  local.newtonTerms(9.93, hxx, hxu);
  EXPECT_GT(local.newtonTermsComputed(), 0);
  EXPECT_LT(local.newtonTermsComputed(), table_size / 4);
  // At a table time the terms are the model's own second derivatives along the iterate;
  // between table times (mid-interval) the interpolation is close to them.
  for (double t : {3.0, 3.025, 7.175}) {
    local.newtonTerms(t, hxx, hxu);
    computeDynamicsSecondDerivatives(*w.problem.model, data, some.trajectory.x(t), some.trajectory.u(t), costate(t));
    ASSERT_GT(data.hess_xx.norm(), 1e-6);
    const bool knot = t == 3.0;
    const double xx_error = (hxx - data.hess_xx).norm() / data.hess_xx.norm();
    const double xu_error = (hxu - data.hess_xu).norm() / (1.0 + data.hess_xu.norm());
    std::printf("t = %.3f: relative error of the tabulated terms %.2e (xx), %.2e (xu)\n", t, xx_error, xu_error);
    EXPECT_LT(xx_error, knot ? 1e-9 : 1e-4) << "t = " << t;
    EXPECT_LT(xu_error, knot ? 1e-9 : 1e-4) << "t = " << t;
  }
  // Down to t = 3.0's stencil (table index 58), in chunks of 12: not the whole table.
  EXPECT_GE(local.newtonTermsComputed(), table_size - 58);
  EXPECT_LE(local.newtonTermsComputed(), table_size - 58 + 12);
}

TEST(Regulator, FeedbackStabilizesAPerturbedArm) {
  WavingMorph w;
  CvodesIntegrator integrator;
  const SolverOptions& options = w.config.options;
  LocalModel local(w.problem, w.initial);  // about the arm hanging at rest
  FeedbackGain regulator;
  ASSERT_TRUE(solveRegulator(local, options, integrator, regulator, nullptr).ok);
  MorphProblem perturbed = w.problem;
  perturbed.initial_state[4] += 1.0;  // shoulder velocity (rad/s): a push
  ASSERT_TRUE(projectOntoConstraints(*perturbed.model, perturbed.initial_state));
  const Curve rest{&w.initial.x, &w.initial.u};
  const ProjectionOutcome closed = project(perturbed, rest, &regulator, options, integrator, nullptr);
  const ProjectionOutcome open = project(perturbed, rest, nullptr, options, integrator, nullptr);
  ASSERT_TRUE(closed.ok && open.ok);
  const Vector x_rest = w.problem.initial_state;
  auto deviation = [&](const ProjectionOutcome& p, double t) { return (p.trajectory.x(t) - x_rest).head(2).norm(); };
  std::printf("joint deviation at 1 s: open loop %.3e, closed loop %.3e\n", deviation(open, 1.0), deviation(closed, 1.0));
  for (double t : {5.0, 9.0})
    std::printf("joint deviation at %.0f s: open loop %.3e, closed loop %.3e\n", t, deviation(open, t), deviation(closed, t));
  EXPECT_GT(deviation(open, 1.0), 1e-2);                          // swinging
  EXPECT_LT(deviation(closed, 1.0), 0.5 * deviation(open, 1.0));  // the regulator brings it back
  EXPECT_LT(deviation(closed, 5.0), 0.1 * deviation(open, 5.0));
  EXPECT_LT(deviation(closed, 9.0), 1e-3 * deviation(closed, 1.0));  // and it keeps decaying
}

TEST(Projection, ADivergingTrialIsAFailedProjectionNotACrash) {
  WavingMorph w;
  SolverOptions options = w.config.options;
  CvodesIntegrator integrator;
  ProjectionOutcome base = project(w.problem, Curve{&w.initial.x, &w.initial.u}, nullptr, options, integrator, nullptr);
  LocalModel local(w.problem, base.trajectory);
  FeedbackGain regulator;
  ASSERT_TRUE(solveRegulator(local, options, integrator, regulator, nullptr).ok);
  DescentDirection direction;
  ASSERT_TRUE(solveDescent(local, false, options, integrator, direction, nullptr).ok);
  const Curve wild{&base.trajectory.x, &base.trajectory.u, &direction.z, &direction.v, 50.0};
  const ProjectionOutcome p = project(w.problem, wild, &regulator, options, integrator, nullptr);
  EXPECT_FALSE(p.ok);
  EXPECT_FALSE(p.message.empty());
}

TEST(Descent, TheRiccatiPassReportsItsStepsAndACapBelowThemFailsIt) {
  // The solver caps a Newton Riccati pass at a multiple of the last steepest pass's
  // steps (a Newton model that is not positive definite stiffens): both ends checked.
  WavingMorph w;
  const SolverOptions options = w.config.options;
  CvodesIntegrator integrator;
  ProjectionOutcome base = project(w.problem, Curve{&w.initial.x, &w.initial.u}, nullptr, options, integrator, nullptr);
  ASSERT_TRUE(base.ok);
  LocalModel local(w.problem, base.trajectory);
  DescentDirection direction;
  const LqOutcome free_pass = solveDescent(local, false, options, integrator, direction, nullptr);
  ASSERT_TRUE(free_pass.ok) << free_pass.message;
  EXPECT_GT(free_pass.riccati_steps, 500);  // 10 s at steps of at most 10 ms
  const LqOutcome capped = solveDescent(local, false, options, integrator, direction, nullptr, free_pass.riccati_steps / 2);
  EXPECT_FALSE(capped.ok);
  EXPECT_NE(capped.message.find("steps"), std::string::npos) << capped.message;
}

TEST(Solver, IterationLimitReturnsTheBestAdmissibleIterate) {
  WavingMorph w;
  SolverOptions options = w.config.options;
  options.max_iterations = 2;
  ProntoSolver solver(w.problem, options);
  const SolverResult r = solver.solve(w.initial);
  EXPECT_EQ(r.status, SolverStatus::kIterationLimit);
  EXPECT_EQ(r.iterations, 2);
  ASSERT_EQ(r.history.size(), 3u);
  EXPECT_DOUBLE_EQ(r.continuous_cost, r.history.back().cost);
  EXPECT_NEAR(r.cost, r.continuous_cost, 1e-2 * r.continuous_cost);
  EXPECT_LT(r.cost, r.history.front().cost);
  EXPECT_LT(sampleResult(w.problem, r.trajectory).max_loop_residual, 1e-9);
}

TEST(Solver, TwoThreadsGiveTheSerialResult) {
  // On two threads the steepest direction is computed beside the regulator, the Newton
  // terms are split, and line-search trials run in pairs (gamma, gamma/2): the first
  // acceptable trial in the serial order must still win.
  WavingMorph w;
  SolverOptions options = w.config.options;
  options.max_iterations = 4;  // steepest iterations whose searches take 2 and 3 trials
  options.threads = 1;
  const SolverResult serial = ProntoSolver(w.problem, options).solve(w.initial);
  options.threads = 2;
  const SolverResult parallel = ProntoSolver(w.problem, options).solve(w.initial);
  ASSERT_EQ(serial.history.size(), parallel.history.size());
  int searches_over_one_trial = 0;
  for (size_t k = 0; k < serial.history.size(); ++k) {
    EXPECT_EQ(serial.history[k].cost, parallel.history[k].cost) << "iteration " << k;
    EXPECT_EQ(serial.history[k].step, parallel.history[k].step) << "iteration " << k;
    EXPECT_EQ(serial.history[k].line_search_trials, parallel.history[k].line_search_trials) << "iteration " << k;
    if (serial.history[k].line_search_trials > 1) ++searches_over_one_trial;
  }
  EXPECT_GE(searches_over_one_trial, 2);  // the pairs were exercised
  EXPECT_EQ(serial.cost, parallel.cost);
}

TEST(Solver, ATolerancePastTheCostsResolutionEndsConvergedAtTheResolution) {
  // The first 2 s of the waving motion, with a tolerance (1e-10 of the cost) that no
  // grid-stored, tolerance-1e-6 integration resolves. The solve must stop at the
  // resolution and say so: either the last direction promises less than the measured
  // evaluation noise, or the steepest Dh.zeta is at round-off (seen with the sample
  // times rounded to nanoseconds, as a ROS goal carries them). Not a failure.
  MorphConfig config = loadMorphConfig("paper_arm");
  config.options.tolerance = 1e-10;
  for (const bool nanoseconds : {false, true}) {
    SourceMotion motion = readSourceCsv(testing::packagePath("data/waving-arm.csv"));
    size_t n = 0;
    while (n < motion.times.size() && motion.times[n] <= 2.0 + 1e-9) ++n;
    motion.times.resize(n);
    motion.positions.conservativeResize(n, Eigen::NoChange);
    if (nanoseconds)
      for (double& t : motion.times) t = std::floor(t) + 1e-9 * std::round((t - std::floor(t)) * 1e9);
    const MorphProblem problem = buildMorphProblem(config, motion);
    const TrajectoryPair initial = constantTrajectory(problem.start_time, problem.end_time, problem.initial_state,
                                                      Vector::Zero(problem.model->numInput()));
    const SolverResult r = ProntoSolver(problem, config.options).solve(initial);
    ASSERT_EQ(r.status, SolverStatus::kConverged) << r.message;
    EXPECT_NE(r.message.find("resolution"), std::string::npos) << r.message;
    // At the optimum to the resolution: the cost's evaluation noise here is ~3e-6 of the
    // cost, and the last Newton iterates' |Dh.zeta| stall near 1e-6 of it (the iterate
    // before them: 1.5e-5).
    EXPECT_LT(std::abs(r.history.back().descent), 5e-6 * r.history.back().cost);
    EXPECT_NEAR(r.history.back().cost, 15.5119, 1e-3);
    for (size_t k = 1; k < r.history.size(); ++k) EXPECT_LT(r.history[k].cost, r.history[k - 1].cost) << "iteration " << k;
  }
}

/// The waving morph on one thread with the package's options changed by `adjust`.
SolverResult solveOnOneThread(const WavingMorph& w, const std::function<void(SolverOptions&)>& adjust) {
  SolverOptions options = w.config.options;
  options.threads = 1;
  adjust(options);
  return ProntoSolver(w.problem, options).solve(w.initial);
}

TEST(Solver, ARegulatorThatDoesNotHoldTheIterateIsAFailedSearchNotAConvergence) {
  // A regulator without its lead time and firmer than the cost's own input weight (0.3
  // of it): its gain (with a terminal layer at T, no lead time) does not hold the
  // iterate, so re-projecting the iterate misses it and every trial fails
  // (measured: after 1 iteration, trials at small steps 1.99 off the local model; at the
  // cost's own weight, the setting this test had first, the current solver converges).
  // That is not the cost's integration noise: the solve must not claim convergence (it
  // did, and then reported the drifted resampling, cost 10454), and it must return the
  // best iterate.
  WavingMorph w;
  const SolverResult r = solveOnOneThread(w, [](SolverOptions& options) {
    options.regulator_lead_time = 0.0;
    options.regulator_input_scale = 0.3;
    options.output_regulator_input_scale = 0.3;
  });
  const double initial_cost = r.history.front().cost;
  if (r.status == SolverStatus::kConverged) {
    // Only if these settings one day converge for real: at the waving optimum.
    EXPECT_LT(r.continuous_cost, 39.7) << r.message;
    return;
  }
  EXPECT_EQ(r.status, SolverStatus::kLineSearchFailed) << r.message;
  EXPECT_NE(r.message.find("does not reproduce the iterate"), std::string::npos) << r.message;
  EXPECT_LT(r.continuous_cost, initial_cost);
  EXPECT_LE(r.cost, 1.5 * r.continuous_cost) << r.message;  // resampled near it, or not resampled
  EXPECT_LT(sampleResult(w.problem, r.trajectory).max_loop_residual, 1e-9);
}

TEST(Solver, AnIterateCostedByALooseTrialIsReEvaluatedNotTakenForTheCostsResolution) {
  // Trials looser than the package's (trial_tolerance_factor 0.01 to 0.05, up to 1e-3):
  // a full Newton step can be accepted at a loose relative tolerance with a cost below
  // its true value, below the optimum's. No step of the next iteration can then pass
  // against it, and without the re-evaluation the solve ended "converged to the cost's
  // resolution" at |Dh.zeta| 4.4x the tolerance (measured, factor 0.02). The iterate must
  // be re-evaluated at the state tolerance and the iteration repeated, to a real
  // convergence. Which settings meet the scenario moves with every change of the path's
  // round-off (5 of these 8 on one build, 2 on the next), so all eight run:
  // each must converge for real, and at least one must have re-evaluated.
  WavingMorph w;
  int re_evaluated = 0;
  for (const double factor : {0.01, 0.02, 0.03, 0.05})
    for (const double loosest : {1e-4, 1e-3}) {
      SCOPED_TRACE("trial_tolerance_factor " + std::to_string(factor) + ", loosest " + std::to_string(loosest));
      const SolverResult r = solveOnOneThread(w, [&](SolverOptions& options) {
        options.trial_tolerance_factor = factor;
        options.loosest_trial_tolerance = loosest;
      });
      ASSERT_EQ(r.status, SolverStatus::kConverged) << r.message;
      for (const IterationReport& h : r.history)
        re_evaluated += h.note.find("the iterate re-evaluated") != std::string::npos;
      EXPECT_EQ(r.message.find("resolution"), std::string::npos) << r.message;
      EXPECT_LE(std::abs(r.history.back().descent), w.config.options.tolerance * r.history.back().cost);
      EXPECT_NEAR(r.continuous_cost, 39.6861, kSameOptimum * 39.6861);
      // The history carries accurate costs: an undercutting one appears only in a note.
      for (size_t k = 1; k < r.history.size(); ++k) EXPECT_LT(r.history[k].cost, r.history[k - 1].cost) << "iteration " << k;
      EXPECT_LE(r.iterations, 15);
    }
  EXPECT_GE(re_evaluated, 1) << "no iterate was re-evaluated (if no accepted trial undercuts the optimum on these "
                                "paths any more, the scenario is not forced)";
}

TEST(Solver, TheWavingMotionSampledAt200HzConvergesToo) {
  // test/data/waving-arm-200hz.csv: the paper's formula at 200 Hz instead of the file's
  // 100 Hz (written by Python, as a user's file would be). On it an iterate costed by a
  // looser trial sat 8e-6 below its accurate cost, which swallowed the last Newton step's
  // actual decrease: no step passed, and the solve ended line_search_failed at |Dh.zeta|
  // 4e-6 h, until a failed search with a loose iterate re-evaluated it too (measured:
  // this test failed before; the case depends on the input's last digits).
  const SourceMotion motion = readSourceCsv(testing::packagePath("test/data/waving-arm-200hz.csv"));
  ASSERT_EQ(motion.times.size(), 2001u);
  const MorphConfig config = loadMorphConfig("paper_arm");
  const MorphProblem problem = buildMorphProblem(config, motion);
  const SolverResult r = ProntoSolver(problem, config.options)
                             .solve(constantTrajectory(problem.start_time, problem.end_time, problem.initial_state,
                                                       Vector::Zero(2)));
  EXPECT_TRUE(r.converged()) << r.message;
  EXPECT_LE(r.iterations, 15);
  EXPECT_NEAR(r.continuous_cost, 39.6862, 1e-3);
}

TEST(Solver, ASteepestConvergenceCheckThatFailsFallsBackToNewtonInTheSameIteration) {
  // The waving morph at a tolerance of 3e-9 of the cost (1.2e-7): after iteration 11 the
  // quadratic model predicts |Dh.zeta| 2e-9 to 5e-9 (below a tenth of the tolerance), the
  // steepest direction measures 4e-7 to 3e-6 (at the cost's resolution), so the same
  // iteration computes Newton after all (which at this resolution may fail and fall back
  // to the steepest direction already at hand), and the solve ends converged at the
  // resolution. (At 1e-8 the steepest 3.9e-7 of one optimized CVODES build
  // met the tolerance, 4.0e-7, by 2 %, and the path was not taken.) (The
  // puppet's 1.0-1.5 s window took this path at its own tolerance in one run and not in
  // another: its steepest |Dh.zeta| there is at its resolution too.)
  // (With regulators kept after the last full steps the iterates differ slightly, and
  // the final steepest Dh.zeta, +2.5e-7, ends the solve at the derivative's resolution
  // instead: a new regulator every iteration keeps this path.)
  WavingMorph w;
  const SolverResult r = solveOnOneThread(w, [](SolverOptions& options) {
    options.tolerance = 3e-9;
    options.regulator_reuse_decrease = 0.0;
  });
  ASSERT_EQ(r.status, SolverStatus::kConverged) << r.message;
  int checks_not_met = 0;
  for (const IterationReport& h : r.history) {
    if (h.note.find("convergence checked by steepest descent") == std::string::npos) continue;
    if (h.note.find("not met") == std::string::npos) continue;
    ++checks_not_met;
    // Newton was computed: it is the direction, or it failed and the note says so.
    EXPECT_TRUE(h.method == DescentMethod::kNewton || h.note.find("Newton direction") != std::string::npos ||
                h.note.find("Newton descent Riccati") != std::string::npos)
        << h.note;
  }
  EXPECT_GE(checks_not_met, 1);
  EXPECT_NEAR(r.continuous_cost, 39.6861, 1e-3);
  EXPECT_LE(r.iterations, 15);
}

TEST_F(WavingResult, NewtonIsTriedOnlyNearTheOptimumAndNeverFailsHere) {
  // SolverOptions::newton_start_descent: Newton only once the last |Dh.zeta| is below
  // that fraction of the cost. Farther out (iteration 7, |Dh.zeta| = 1.2 h) the arm's
  // Newton Riccati met a conjugate point: 7 % of the morph for a fall-back.
  const auto& h = result_->history;
  const double start = waving_->config.options.newton_start_descent;
  int newton = 0;
  for (size_t k = 1; k < h.size(); ++k) {
    const bool attempted = h[k].method == DescentMethod::kNewton || h[k].note.find("Newton") != std::string::npos;
    if (!attempted) continue;
    ++newton;
    EXPECT_LT(std::abs(h[k - 1].descent), start * h[k].cost) << "iteration " << k;
    EXPECT_EQ(h[k].note.find("Newton descent Riccati"), std::string::npos) << "iteration " << k << ": " << h[k].note;
    EXPECT_EQ(h[k].note.find("not a descent direction"), std::string::npos) << "iteration " << k << ": " << h[k].note;
  }
  EXPECT_GE(newton, 3);
}

TEST_F(WavingResult, LinearizationsAreCoarseOnlyFarFromTheOptimum) {
  // SolverOptions::far_linearization_spacing: while the last |Dh.zeta| is at least
  // newton_start_descent h (steepest descent only), the linearization's knots are that
  // far apart; every Newton direction and the convergence check use the fine ones.
  const SolverOptions& o = waving_->config.options;
  const double far = std::max(o.linearization_spacing, o.far_linearization_spacing);
  ASSERT_GT(far, o.linearization_spacing);  // else this test says nothing
  const auto& h = result_->history;
  int coarse = 0;
  for (size_t k = 0; k < h.size(); ++k) {
    const bool far_out = k == 0 || std::abs(h[k - 1].descent) >= o.newton_start_descent * h[k].cost;
    EXPECT_DOUBLE_EQ(h[k].linearization_spacing, far_out ? far : o.linearization_spacing) << "iteration " << k;
    if (h[k].method == DescentMethod::kNewton) {
      EXPECT_DOUBLE_EQ(h[k].linearization_spacing, o.linearization_spacing) << "iteration " << k;
    }
    coarse += h[k].linearization_spacing == far;
  }
  EXPECT_GE(coarse, 5);
  EXPECT_DOUBLE_EQ(h.back().linearization_spacing, o.linearization_spacing);  // the convergence test
}

TEST_F(WavingResult, FarIterationEconomiesReachTheSameOptimum) {
  // Far from the optimum the linearization is coarser and the steepest LQ solves looser:
  // their directions are a little off, the path differs, the optimum must not (both
  // measured at 12 iterations, costs 39.68621 and 39.68621). The suite's morph (the
  // config's options: one thread, the far economies on) against one with them off.
  // Both end where the last Newton step meets the LQ solves' absolute-tolerance floor
  // (|Dh.zeta| 1e-5 to 1e-4), so their costs agree to that noise,
  // not to the tolerance: on another CPU of this VM (other round-off) 39.68608 against
  // 39.68613. kSameOptimum is 10x the tolerance; an unfinished Newton phase (one
  // iteration short) is 1.4e-3 off.
  const SolverResult fine = solveOnOneThread(*waving_, [](SolverOptions& options) {
    options.far_linearization_spacing = options.linearization_spacing;
    options.far_riccati_tolerance_scale = 1.0;
  });
  const SolverResult& coarse = *result_;
  ASSERT_EQ(fine.status, SolverStatus::kConverged) << fine.message;
  ASSERT_EQ(coarse.status, SolverStatus::kConverged) << coarse.message;
  for (const IterationReport& r : fine.history)
    EXPECT_DOUBLE_EQ(r.linearization_spacing, waving_->config.options.linearization_spacing);
  EXPECT_NEAR(coarse.continuous_cost, fine.continuous_cost, kSameOptimum * fine.continuous_cost);
  EXPECT_LE(coarse.iterations, 15);
}

/// A Newton direction about `local` (costate, Newton terms, Newton Riccati), as the solver
/// computes it, and its gains (Ko, vo).
DescentDirection newtonDirection(LocalModel& local, const SolverOptions& options, CvodesIntegrator& integrator,
                                 CubicSpline* gains = nullptr) {
  FeedbackGain regulator;
  EXPECT_TRUE(solveRegulator(local, options, integrator, regulator, nullptr).ok);
  DenseTrajectory costate;
  EXPECT_TRUE(solveCostate(local, &regulator, options, integrator, costate, nullptr).ok);
  local.tabulateNewtonTerms(costate, options.newton_table_spacing, 1);
  DescentDirection direction;
  const LqOutcome lq = solveDescent(local, true, options, integrator, direction, nullptr, 0, gains);
  EXPECT_TRUE(lq.ok) << lq.message;
  return direction;
}

/// Largest |a(t) - b(t)| over the grid.
double maxDifference(const DenseTrajectory& a, const DenseTrajectory& b, const std::vector<double>& grid) {
  double d = 0.0;
  for (double t : grid) d = std::max(d, (a(t) - b(t)).lpNorm<Eigen::Infinity>());
  return d;
}

double maxNorm(const DenseTrajectory& a, const std::vector<double>& grid) {
  double d = 0.0;
  for (double t : grid) d = std::max(d, a(t).lpNorm<Eigen::Infinity>());
  return d;
}

TEST(Newton, TheNewtonGainKeptAtItsOwnIterateGivesTheNewtonDirection) {
  // solveDescentWithGain solves only the affine term with a given Ko: with the Newton
  // Riccati's own Ko about the same linearization, the LQ solution is the same. (At the
  // LQ solves' production tolerances both carry their integration noise: measured 3e-4
  // of Dh.zeta, 1 % of v; here tight: measured 1.2e-7 of Dh.zeta, 1.0e-5 of z, 3.3e-4
  // of v, where a wrong term of the affine equation is off by a sizeable fraction.)
  WavingMorph w;
  SolverOptions options = w.config.options;
  options.threads = 1;
  options.max_iterations = 10;  // in the Newton phase: its model is positive definite
  const SolverResult near = ProntoSolver(w.problem, options).solve(w.initial);
  ASSERT_EQ(near.iterations, 10) << near.message;
  options.riccati_integration.relative_tolerance = 1e-9;
  options.riccati_integration.absolute_tolerance = 1e-11;
  options.direction_integration.relative_tolerance = 1e-9;
  options.direction_integration.absolute_tolerance = 1e-11;
  CvodesIntegrator integrator;
  LocalModel local(w.problem, near.trajectory, 1, options.linearization_spacing);
  CubicSpline gains;
  const DescentDirection newton = newtonDirection(local, options, integrator, &gains);
  ASSERT_LT(newton.descent, 0.0);
  DescentDirection kept;
  const LqOutcome lq = solveDescentWithGain(local, gains, options, integrator, kept, nullptr);
  ASSERT_TRUE(lq.ok) << lq.message;
  const double dz = maxDifference(kept.z, newton.z, w.problem.grid) / maxNorm(newton.z, w.problem.grid);
  const double dv = maxDifference(kept.v, newton.v, w.problem.grid) / maxNorm(newton.v, w.problem.grid);
  std::printf("Dh.zeta: Newton %.9e, its gain kept %.9e; z, v differ by %.2e, %.2e of their largest\n",
              newton.descent, kept.descent, dz, dv);
  EXPECT_NEAR(kept.descent, newton.descent, 1e-6 * std::abs(newton.descent));
  EXPECT_LT(dz, 1e-4);
  EXPECT_LT(dv, 3e-3);
}

/// Tight options, one thread, 10 iterations: the waving morph's iterate in its Newton
/// phase (for checks of Newton directions about it).
SolverOptions nearOptimumOptions(const WavingMorph& w) {
  SolverOptions options = tightOptions(w.config.options);
  options.threads = 1;
  options.max_iterations = 10;
  return options;
}

TEST(Newton, AnImplicitRiccatiWithStructuredNewtonSystemsGivesTheDenseOnesDirectionAndGain) {
  // newton_riccati_structured: the Newton Riccati by BDF whose Newton systems are solved
  // by Bartels-Stewart (RiccatiNewtonSystems) instead of a dense LU of the packed
  // Jacobian; likewise the regulator with regulator_integration.structured_newton. The
  // same LQ solutions to the integrations' accuracy (tight here).
  WavingMorph w;
  const SolverOptions options = nearOptimumOptions(w);
  const SolverResult near = ProntoSolver(w.problem, options).solve(w.initial);
  ASSERT_EQ(near.iterations, 10) << near.message;
  CvodesIntegrator integrator;
  LocalModel local(w.problem, near.trajectory, 1, options.linearization_spacing);
  const DescentDirection dense = newtonDirection(local, options, integrator);
  SolverOptions structured = options;
  structured.newton_riccati_structured = true;
  structured.regulator_integration.structured_newton = true;
  const DescentDirection by_structure = newtonDirection(local, structured, integrator);
  std::printf("Dh.zeta: dense LU %.9e, structured %.9e\n", dense.descent, by_structure.descent);
  ASSERT_LT(dense.descent, 0.0);
  EXPECT_NEAR(by_structure.descent, dense.descent, 1e-6 * std::abs(dense.descent));
  // (z through the regulator too, whose costate weights the Newton terms: measured 1.3e-5.)
  EXPECT_LT(maxDifference(by_structure.z, dense.z, w.problem.grid), 1e-4 * maxNorm(dense.z, w.problem.grid));
  FeedbackGain gain_dense, gain_structured;
  ASSERT_TRUE(solveRegulator(local, options, integrator, gain_dense, nullptr).ok);
  ASSERT_TRUE(solveRegulator(local, structured, integrator, gain_structured, nullptr).ok);
  Matrix k_dense, k_structured;
  double largest = 0.0, difference = 0.0;
  for (double t : w.problem.grid) {
    gain_dense.evaluate(t, k_dense);
    gain_structured.evaluate(t, k_structured);
    largest = std::max(largest, k_dense.cwiseAbs().maxCoeff());
    difference = std::max(difference, (k_structured - k_dense).cwiseAbs().maxCoeff());
  }
  // The regulator's loose tolerances (1e-4): gains to about that.
  EXPECT_LT(difference, 1e-2 * largest) << difference << " of " << largest;
}

TEST(Newton, ANewtonGainKeptForTheNextIterateGivesADescentDirectionItsDhZetaMeasures) {
  // After a full Newton step the kept gain's direction about the new iterate: a descent
  // direction whose Dh.zeta is the projected cost's derivative along it (finite
  // difference, tight tolerances), close to the fresh Newton direction's there.
  WavingMorph w;
  const SolverOptions options = nearOptimumOptions(w);
  const SolverResult near = ProntoSolver(w.problem, options).solve(w.initial);
  ASSERT_EQ(near.iterations, 10) << near.message;
  CvodesIntegrator integrator;
  LocalModel here(w.problem, near.trajectory, 1, options.linearization_spacing);
  CubicSpline step_gains;
  const DescentDirection step = newtonDirection(here, options, integrator, &step_gains);
  FeedbackGain regulator;
  ASSERT_TRUE(solveRegulator(here, options, integrator, regulator, nullptr).ok);
  const Curve full{&near.trajectory.x, &near.trajectory.u, &step.z, &step.v, 1.0};
  const ProjectionOutcome next = project(w.problem, full, &regulator, options, integrator, nullptr);
  ASSERT_TRUE(next.ok) << next.message;
  ASSERT_LT(next.cost, near.continuous_cost);

  LocalModel there(w.problem, next.trajectory, 1, options.linearization_spacing);
  DescentDirection kept;
  ASSERT_TRUE(solveDescentWithGain(there, step_gains, options, integrator, kept, nullptr).ok);
  const DescentDirection fresh = newtonDirection(there, options, integrator);
  std::printf("at the next iterate: Dh.zeta with the kept gain %.6e, fresh Newton %.6e (this one %.6e)\n",
              kept.descent, fresh.descent, step.descent);
  ASSERT_LT(kept.descent, 0.0);
  EXPECT_LT(std::abs(kept.descent), 0.1 * std::abs(step.descent));  // the step did its work
  EXPECT_NEAR(kept.descent, fresh.descent, 0.2 * std::abs(fresh.descent));

  FeedbackGain regulator_there;
  ASSERT_TRUE(solveRegulator(there, options, integrator, regulator_there, nullptr).ok);
  const ProjectionOutcome base =
      project(w.problem, Curve{&next.trajectory.x, &next.trajectory.u}, &regulator_there, options, integrator, nullptr);
  ASSERT_TRUE(base.ok);
  const double gamma = 1e-2;
  const Curve curve{&next.trajectory.x, &next.trajectory.u, &kept.z, &kept.v, gamma};
  const ProjectionOutcome trial = project(w.problem, curve, &regulator_there, options, integrator, nullptr);
  ASSERT_TRUE(trial.ok);
  // Along a (near-)Newton direction h(gamma) ~ h + Dh.zeta (gamma - gamma^2 / 2), so the
  // difference quotient is Dh.zeta (1 - gamma / 2). Measured: within 0.2 %.
  const double slope = (trial.cost - base.cost) / gamma;
  std::printf("finite-difference slope %.6e (gamma %.0e)\n", slope, gamma);
  EXPECT_NEAR(slope, kept.descent * (1.0 - 0.5 * gamma), 0.02 * std::abs(kept.descent));
}

TEST_F(WavingResult, ANewtonGainIsKeptOnlyAfterAFullNewtonStepInTheQuadraticPhase) {
  // SolverOptions::newton_gain_reuse_ratio: kept for the next iteration after a fresh
  // Newton step of gamma = 1 whose |Dh.zeta| fell below that fraction of the one before,
  // its direction taken only within newton_gain_reuse_within x the tolerance.
  const auto& h = result_->history;
  const double ratio = waving_->config.options.newton_gain_reuse_ratio;
  ASSERT_GT(ratio, 0.0);  // else this test says nothing
  int kept = 0;
  for (size_t k = 0; k < h.size(); ++k) {
    if (!h[k].newton_gain_kept) continue;
    ++kept;
    ASSERT_GE(k, 2u);
    EXPECT_EQ(h[k].method, DescentMethod::kNewton) << "iteration " << k;
    EXPECT_EQ(h[k - 1].method, DescentMethod::kNewton) << "iteration " << k;
    EXPECT_FALSE(h[k - 1].newton_gain_kept) << "iteration " << k << ": kept twice";
    EXPECT_EQ(h[k - 1].step, 1.0) << "iteration " << k;
    EXPECT_LT(std::abs(h[k - 1].descent), ratio * std::abs(h[k - 2].descent)) << "iteration " << k;
    EXPECT_LT(h[k].descent, 0.0) << "iteration " << k;
    EXPECT_LE(std::abs(h[k].descent),
              waving_->config.options.newton_gain_reuse_within * waving_->config.options.tolerance * h[k].cost)
        << "iteration " << k;
  }
  EXPECT_EQ(kept, 1);  // the arm's last Newton iteration (measured: 11)
  // Without it: the same iterations (a fresh Newton Riccati at iteration 11), the same optimum.
  const SolverResult fresh = solveOnOneThread(*waving_, [](SolverOptions& o) { o.newton_gain_reuse_ratio = 0.0; });
  ASSERT_EQ(fresh.status, SolverStatus::kConverged) << fresh.message;
  for (const IterationReport& r : fresh.history) EXPECT_FALSE(r.newton_gain_kept);
  EXPECT_LE(result_->iterations, fresh.iterations);
  EXPECT_NEAR(result_->continuous_cost, fresh.continuous_cost, kSameOptimum * fresh.continuous_cost);
  // A kept gain's direction that does not promise the last step (here: within 0.5x the
  // tolerance; the arm's is 4x) is replaced by a fresh one, and the note says why.
  const SolverResult strict = solveOnOneThread(*waving_, [](SolverOptions& o) { o.newton_gain_reuse_within = 0.5; });
  ASSERT_EQ(strict.status, SolverStatus::kConverged) << strict.message;
  int replaced = 0;
  for (const IterationReport& r : strict.history) {
    EXPECT_FALSE(r.newton_gain_kept);
    replaced += r.note.find("more than 0.5 x the tolerance: a fresh one") != std::string::npos;
  }
  EXPECT_EQ(replaced, 1);
  EXPECT_EQ(strict.iterations, fresh.iterations);
  EXPECT_NEAR(strict.continuous_cost, fresh.continuous_cost, kSameOptimum * fresh.continuous_cost);
}

TEST(Options, NewOptionsAreReadFromYamlAndBadValuesNamed) {
  SolverOptions o;
  applyOptions(YAML::Load("{initial_guess: string_tracking, string_tracking_bandwidth: 3, newton_start_descent: 0.2, regulator_reuse_decrease: 0, newton_gain_reuse_ratio: 0, newton_gain_reuse_within: 3, "
                          "far_linearization_spacing: 0.03, far_riccati_tolerance_scale: 3, "
                          "output_integration: {explicit_runge_kutta: false}, state_integration: {record_refinement: 10}}"),
               o, "test.yaml");
  applyOptions(YAML::Load("{max_wall_time: 2.5, newton_riccati_structured: true, "
                          "direction_integration: {stiff: true, relative_tolerance: 1e-5, record_refinement: 0}}"),
               o, "test.yaml");
  EXPECT_DOUBLE_EQ(o.max_wall_time, 2.5);
  EXPECT_TRUE(o.newton_riccati_structured);
  EXPECT_TRUE(o.direction_integration.stiff);
  EXPECT_DOUBLE_EQ(o.direction_integration.relative_tolerance, 1e-5);
  EXPECT_DOUBLE_EQ(o.direction_integration.record_refinement, 0.0);
  EXPECT_DOUBLE_EQ(o.state_integration.record_refinement, 10.0);
  EXPECT_EQ(o.initial_guess, "string_tracking");
  EXPECT_EQ(SolverOptions().initial_guess, "given");  // the benchmarks' rest start
  EXPECT_DOUBLE_EQ(o.string_tracking_bandwidth, 3.0);
  EXPECT_DOUBLE_EQ(o.far_linearization_spacing, 0.03);
  EXPECT_DOUBLE_EQ(o.far_riccati_tolerance_scale, 3.0);
  EXPECT_DOUBLE_EQ(o.newton_start_descent, 0.2);
  EXPECT_DOUBLE_EQ(o.regulator_reuse_decrease, 0.0);
  EXPECT_DOUBLE_EQ(o.newton_gain_reuse_ratio, 0.0);
  EXPECT_DOUBLE_EQ(o.newton_gain_reuse_within, 3.0);
  EXPECT_FALSE(o.output_integration.explicit_runge_kutta);
  EXPECT_TRUE(SolverOptions().output_integration.explicit_runge_kutta);  // the default
  for (const char* bad :
       {"{newton_start_descent: 0}", "{regulator_reuse_decrease: -1}", "{far_linearization_spacing: 0}",
        "{far_riccati_tolerance_scale: 0.5}", "{state_integration: {record_refinement: -1}}",
        "{kept_regulator_trials: 0}", "{newton_gain_reuse_ratio: -0.1}", "{newton_gain_reuse_within: -1}",
        "{initial_guess: rest}", "{string_tracking_bandwidth: 0}", "{max_wall_time: -1}",
        "{max_wall_time: .inf}"}) {
    try {
      SolverOptions fresh;
      applyOptions(YAML::Load(bad), fresh, "test.yaml");
      ADD_FAILURE() << bad << " was accepted";
    } catch (const MorphError& e) {
      const std::string field = std::string(bad).substr(1, std::string(bad).find(':') - 1);
      EXPECT_NE(std::string(e.what()).find("test.yaml." + field), std::string::npos) << e.what();
    }
  }
}

TEST(Options, AKeyThatIsNotANameIsRefusedNamingWhere) {
  // A fuzzer input: a mapping as a key ("? {a: 1} : 2") escaped as yaml-cpp's conversion error.
  SolverOptions o;
  for (const char* bad : {"? {a: 1}\n: 2\n", "state_integration: {? [1, 2] : 3}\n"}) {
    try {
      applyOptions(YAML::Load(bad), o, "test.yaml");
      ADD_FAILURE() << bad << " was accepted";
    } catch (const MorphError& e) {
      EXPECT_NE(std::string(e.what()).find("a key that is not a name"), std::string::npos) << e.what();
    }
  }
}

TEST_F(WavingResult, StringTrackingStartsNearerTheOptimumAndReachesTheSameOne) {
  // The rest start (the benchmark's) against the strings playing the map's motion:
  // measured 12 against 7 iterations, the same optimum to 1.2e-6 or better (relative, on the builds measured).
  SolverOptions options = waving_->config.options;
  options.initial_guess = "string_tracking";
  const SolverResult tracked = ProntoSolver(waving_->problem, options).solve(waving_->initial);
  ASSERT_TRUE(tracked.converged()) << tracked.message;
  EXPECT_EQ(tracked.initial_guess, "string_tracking");
  EXPECT_TRUE(tracked.initial_guess_failure.empty()) << tracked.initial_guess_failure;
  EXPECT_EQ(result_->initial_guess, "given");
  ASSERT_FALSE(tracked.history.empty());
  EXPECT_GT(std::abs(tracked.history.front().cost - result_->history.front().cost), 1.0);  // another start
  EXPECT_LT(tracked.iterations, result_->iterations);
  EXPECT_NEAR(tracked.continuous_cost, result_->continuous_cost, 1e-5 * result_->continuous_cost);
}

TEST_F(WavingResult, AStringTrackingThatFailsFallsBackToTheGivenCurveAndSaysWhy) {
  // A step budget the quiet rest trajectory fits in (409 steps) and the string
  // tracking does not: the solve starts from the given curve, and its message says why.
  SolverOptions options = waving_->config.options;
  options.state_integration.max_steps = 700;
  const SolverResult r = firstIterationFromStringTracking(options);
  EXPECT_NE(r.message.find("string tracking projection: more than 700 steps"), std::string::npos) << r.message;
  EXPECT_EQ(r.initial_guess_failure.rfind("string tracking projection: more than 700 steps", 0), 0u) << r.initial_guess_failure;
  expectTheGivenStart(r);
}

TEST_F(WavingResult, AStringTrackingWhoseFirstIterationFailsFallsBackToTheGivenCurveAndSaysWhy) {
  // String tracking simulates, but the regulator Riccati along it does not fit a step
  // budget that the one along the rest trajectory fits in (measured: 907 and 349 steps
  // of 600): the solve starts again from the given curve, and its message says why.
  SolverOptions options = waving_->config.options;
  options.regulator_integration.max_steps = 600;
  const SolverResult r = firstIterationFromStringTracking(options);
  EXPECT_EQ(r.status, SolverStatus::kIterationLimit) << r.message;
  const std::string said = "the solve from string tracking ended failed after 0 iterations: ";
  EXPECT_EQ(r.initial_guess_failure.rfind(said, 0), 0u) << r.initial_guess_failure;
  EXPECT_NE(r.initial_guess_failure.find("regulator Riccati"), std::string::npos) << r.initial_guess_failure;
  EXPECT_NE(r.message.find(said), std::string::npos) << r.message;
  expectTheGivenStart(r);
}

TEST_F(WavingResult, RiccatisWhoseAdamsStepsRunOutOfBudgetAreSolvedByBdfWithTheSameDirection) {
  // At the rest start the arm's Riccatis take Adams 1636 steps (the regulator) and 4463
  // (the steepest direction), BDF 349 and 643 (measured). With a budget of 1000 both
  // Adams passes run out, as on a stiff iterate of the puppet's, and BDF finishes them:
  // the first iteration's steepest Dh.zeta is the default's (BDF) to the Riccati's
  // tolerance. Without that fall-back the solve ends failed at iteration 0.
  SolverOptions options = waving_->config.options;
  for (IntegratorSettings* s : {&options.regulator_integration, &options.riccati_integration}) {
    s->stiff = false;
    s->max_steps = 1000;
  }
  options.max_iterations = 0;
  const SolverResult r = ProntoSolver(waving_->problem, options).solve(waving_->initial);
  EXPECT_EQ(r.status, SolverStatus::kIterationLimit) << r.message;
  ASSERT_FALSE(r.history.empty());
  const IterationReport& first = result_->history.front();
  EXPECT_NEAR(r.history.front().cost, first.cost, 1e-6 * first.cost);
  EXPECT_NEAR(r.history.front().descent, first.descent, 1e-3 * std::abs(first.descent));
}

TEST_F(WavingResult, RegulatorsAreKeptOnlyAfterFullStepsThatLoweredTheCostByLittle) {
  // SolverOptions::regulator_reuse_decrease: kept after a full step while the cost has
  // fallen by less than that fraction since the regulator was built.
  const auto& h = result_->history;
  const double fraction = waving_->config.options.regulator_reuse_decrease;
  int kept = 0;
  double built_at_cost = h.front().cost;
  ASSERT_FALSE(h.front().regulator_kept);
  for (size_t k = 1; k < h.size(); ++k) {
    if (!h[k].regulator_kept) {
      built_at_cost = h[k].cost;
      continue;
    }
    ++kept;
    EXPECT_EQ(h[k - 1].step, 1.0) << "iteration " << k;
    EXPECT_LT(built_at_cost - h[k].cost, fraction * h[k].cost) << "iteration " << k;
  }
  EXPECT_GE(kept, 2);  // the arm's last iterations move the iterate little
  // A new regulator every iteration: the same optimum (to its convergence noise, see
  // kSameOptimum; 39.68608 against 39.68618 on one CPU of this VM) in as many iterations
  // give or take the last one (which one meets that noise).
  SolverOptions fresh = waving_->config.options;
  fresh.regulator_reuse_decrease = 0.0;
  const SolverResult r = ProntoSolver(waving_->problem, fresh).solve(waving_->initial);
  ASSERT_EQ(r.status, SolverStatus::kConverged) << r.message;
  for (const IterationReport& report : r.history) EXPECT_FALSE(report.regulator_kept);
  EXPECT_NEAR(r.iterations, result_->iterations, 1);
  EXPECT_NEAR(r.continuous_cost, result_->continuous_cost, kSameOptimum * r.continuous_cost);
  std::printf("%d of %zu iterations kept the regulator\n", kept, h.size());
}

TEST(Solver, SteepestDirectionsWithTheKeptRegulatorsGainDescendToTheSameOptimum) {
  // Steepest descent only (conjugate directions, as the puppet's), regulators kept after
  // full steps that lowered the cost by little: while one is kept, so is the steepest
  // Riccati's gain (SolverOptions::steepest_gain_reuse), and only the affine term is
  // solved. Each such direction must be a descent one close to the fresh direction at the
  // same iterate (the same path up to the first kept gain), and the solve must end where
  // fresh directions take it.
  WavingMorph w;
  auto steepestOnly = [&](bool reuse) {
    return solveOnOneThread(w, [&](SolverOptions& options) {
      options.steepest_iterations = 200;  // never Newton
      options.steepest_conjugate = true;
      options.steepest_gain_reuse = reuse ? 3 : 0;
      options.max_iterations = 200;
    });
  };
  const SolverResult kept = steepestOnly(true), fresh = steepestOnly(false);
  ASSERT_EQ(kept.status, SolverStatus::kConverged) << kept.message;
  ASSERT_EQ(fresh.status, SolverStatus::kConverged) << fresh.message;
  int first_kept = -1, uses = 0;
  for (size_t k = 0; k < kept.history.size(); ++k) {
    const IterationReport& h = kept.history[k];
    if (!h.steepest_gain_kept) continue;
    ++uses;
    if (first_kept < 0) first_kept = static_cast<int>(k);
    EXPECT_TRUE(h.regulator_kept) << "iteration " << k;
    EXPECT_LT(h.descent, 0.0) << "iteration " << k;
    if (k >= 3) {
      EXPECT_FALSE(kept.history[k - 1].steepest_gain_kept && kept.history[k - 2].steepest_gain_kept &&
                   kept.history[k - 3].steepest_gain_kept)
          << "iteration " << k << ": a gain kept for more than 3 iterations";
    }
  }
  for (const IterationReport& h : fresh.history) EXPECT_FALSE(h.steepest_gain_kept);
  ASSERT_GE(uses, 3) << "too few kept gains for the test to mean anything";
  ASSERT_LT(first_kept, static_cast<int>(fresh.history.size()));
  const IterationReport& a = kept.history[first_kept];
  const IterationReport& b = fresh.history[first_kept];
  EXPECT_NEAR(a.cost, b.cost, 1e-9 * b.cost);  // the same iterate
  EXPECT_NEAR(a.descent, b.descent, 0.2 * std::abs(b.descent));
  EXPECT_NEAR(kept.continuous_cost, fresh.continuous_cost, kSameOptimum * fresh.continuous_cost);
  std::printf("kept steepest gain in %d of %d iterations (fresh: %d iterations); first at %d: Dh.zeta %.6g against %.6g\n",
              uses, kept.iterations, fresh.iterations, first_kept, a.descent, b.descent);
}

TEST(Solver, ASearchThatFailsWithAKeptRegulatorIsRepeatedWithANewOne) {
  // Regulators kept after every full step (a huge reuse fraction), few trials a search,
  // and a tolerance past the cost's resolution: the solve goes on at the optimum until a
  // search accepts nothing, and where the step before it was a full one, that search is
  // judged with a kept regulator. The iteration is repeated with a new one and says so;
  // its search may then fail on its own (at the cost's resolution), but a solve never
  // ends on a search judged with a kept regulator. Which settings meet the scenario moves
  // with the path's round-off (grid-only records met it on one build, refined ones
  // on another), so several are run: each must keep the rules, and at least one must meet it.
  WavingMorph w;
  int repeated = 0;
  for (const double refinement : {0.0, 3.0}) {
    for (const int trials : {3, 4}) {
      SCOPED_TRACE("record_refinement " + std::to_string(refinement) + ", trials " + std::to_string(trials));
      const SolverResult r = solveOnOneThread(w, [&](SolverOptions& options) {
        options.regulator_reuse_decrease = 1e9;
        // The regulator's rule alone: with the steepest gain kept beside each kept
        // regulator, this path reached a search that 3 or 4 trials cannot finish far
        // from the optimum (39.747, grid-only records).
        options.steepest_gain_reuse = 0;
        options.max_line_search_trials = trials;
        options.tolerance = 1e-12;
        options.state_integration.record_refinement = refinement;
      });
      ASSERT_FALSE(r.history.empty());
      for (const IterationReport& h : r.history) {
        if (h.note.find("no step was accepted with the kept regulator") == std::string::npos) continue;
        ++repeated;
        EXPECT_FALSE(h.regulator_kept);
      }
      if (r.status == SolverStatus::kLineSearchFailed) {
        EXPECT_FALSE(r.history.back().regulator_kept);
      }
      EXPECT_NEAR(r.continuous_cost, 39.6861, 1e-3);
    }
  }
  EXPECT_GE(repeated, 1) << "no setting met a search that failed with a kept regulator";
}

TEST(Solver, AKeptRegulatorGetsOnlyItsTrialsBeforeANewOne) {
  // Regulators kept after every full step, and one trial for a kept one: a search that
  // needs a second (the first Newton step is a half step here) is cut after the first and
  // its iteration repeated with a new regulator, which then finds the step; the solve
  // still converges to the waving optimum.
  WavingMorph w;
  const SolverResult r = solveOnOneThread(w, [](SolverOptions& options) {
    options.regulator_reuse_decrease = 1e9;
    options.kept_regulator_trials = 1;
  });
  int cut = 0;
  for (const IterationReport& h : r.history)
    cut += h.note.find("no step was accepted with the kept regulator in 1 trial:") != std::string::npos;
  EXPECT_GE(cut, 1) << "no kept-regulator search was cut after its one trial";
  EXPECT_TRUE(r.converged()) << r.message;
  EXPECT_NEAR(r.continuous_cost, 39.6862, 1e-3);
}

TEST(Solver, CancelStopsTheSolveAndKeepsTheBestIterate) {
  WavingMorph w;
  ProntoSolver solver(w.problem, w.config.options);
  std::atomic<bool> cancel{false};
  std::atomic<int> iterations_seen{0};
  std::chrono::steady_clock::time_point cancelled_at;
  SolverResult r;
  std::thread worker([&] {
    r = solver.solve(w.initial, [&](const IterationReport&) {
      if (++iterations_seen == 2) {
        cancelled_at = std::chrono::steady_clock::now();
        cancel = true;
      }
    }, &cancel);
  });
  worker.join();
  const double latency = std::chrono::duration<double>(std::chrono::steady_clock::now() - cancelled_at).count();
  EXPECT_EQ(r.status, SolverStatus::kCancelled) << r.message;
  EXPECT_EQ(r.iterations, 2);
  EXPECT_LT(r.cost, r.history.front().cost);
  EXPECT_LT(sampleResult(w.problem, r.trajectory).max_loop_residual, 1e-9);
  EXPECT_LT(latency, 5.0);  // functional check only; latency is measured by the benchmark
  EXPECT_DOUBLE_EQ(r.cost, r.continuous_cost);  // the iterate itself, not resampled
  EXPECT_LT(r.cost, r.history.back().cost);     // the step accepted before the cancel is kept
}

TEST(Solver, AWallTimeBudgetStopsTheSolveWithTheBestIterateSoFar) {
  WavingMorph w;
  const SolverResult full = ProntoSolver(w.problem, w.config.options).solve(w.initial);
  ASSERT_TRUE(full.converged()) << full.message;
  SolverOptions options = w.config.options;
  options.max_wall_time = full.wall_time_s / 4;  // a quarter of what the morph takes
  const SolverResult r = ProntoSolver(w.problem, options).solve(w.initial);
  EXPECT_EQ(r.status, SolverStatus::kTimeLimit) << r.message;
  EXPECT_NE(r.message.find("max_wall_time"), std::string::npos) << r.message;
  EXPECT_GE(r.wall_time_s, options.max_wall_time);
  EXPECT_LT(r.iterations, full.iterations);
  if (!r.trajectory.x.empty()) {  // the first iterate was done: the best so far, admissible
    EXPECT_LE(r.cost, r.history.front().cost);
    EXPECT_LT(sampleResult(w.problem, r.trajectory).max_loop_residual, 1e-9);
    EXPECT_DOUBLE_EQ(r.cost, r.continuous_cost);  // not resampled: that would take more time
  }
  // A cancel stays a cancel with a budget set.
  std::atomic<bool> cancel{true};
  options.max_wall_time = 100.0;
  EXPECT_EQ(ProntoSolver(w.problem, options).solve(w.initial, {}, &cancel).status, SolverStatus::kCancelled);
}

TEST(Solver, DynamicsThatCannotBeEvaluatedEndTheSolveWithANamedFailureNotACrash) {
  // A user's absurd masses: the dynamics' KKT system is singular in double precision
  // at the first iterate already.
  for (double mass : {1e300, 1.7e308}) {
    WavingMorph w;
    PaperArmParameters p;
    p.upper_mass = mass;
    w.config.model = std::make_shared<const Model>(paperArmDescription(p));
    const MorphProblem problem = buildMorphProblem(w.config, w.motion);
    SolverResult r;
    ASSERT_NO_THROW(r = ProntoSolver(problem, w.config.options).solve(w.initial)) << mass;
    EXPECT_EQ(r.status, SolverStatus::kFailed) << mass;
    EXPECT_NE(r.message.find("the solve failed after 0 iterations"), std::string::npos) << r.message;
    EXPECT_NE(r.message.find("singular"), std::string::npos) << r.message;
  }
  // Not finite: refused with the model.
  PaperArmParameters p;
  p.upper_mass = std::numeric_limits<double>::quiet_NaN();
  try {
    Model model(paperArmDescription(p));
    ADD_FAILURE() << "a NaN mass was accepted";
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("mass must be a finite number"), std::string::npos) << e.what();
  }
}

TEST(Solver, AnythingThatThrowsMidSolveEndsItFailedWithTheBestIterateSoFar) {
  WavingMorph w;
  const SolverResult r = ProntoSolver(w.problem, w.config.options).solve(w.initial, [](const IterationReport& report) {
    if (report.iteration == 3) throw std::runtime_error("the callback gave up");
  });
  EXPECT_EQ(r.status, SolverStatus::kFailed);
  EXPECT_NE(r.message.find("the callback gave up"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("best admissible iterate so far"), std::string::npos) << r.message;
  ASSERT_FALSE(r.trajectory.x.empty());
  EXPECT_GE(r.iterations, 3);
  EXPECT_LT(r.cost, r.history.front().cost);
  EXPECT_LT(sampleResult(w.problem, r.trajectory).max_loop_residual, 1e-9);
}

TEST(Solver, AMotionWithFeaturesBetweenTheSamplesConvergesOnRefinedRecords) {
  // 4 s of the waving motion with +-0.017 rad of uniform noise at 120 Hz, smoothed at
  // 5 Hz as motion capture would be: what is left varies within the 10 ms grid. Iterates
  // and directions stored only at the grid stall short of convergence (their Hermite
  // interpolation is not the solution the trials integrate); with the step ends kept
  // where the grid misses (IntegratorSettings::record_refinement, the default) Newton
  // converges. It is the direction's record that matters: with only the iterates at the
  // grid it converges too.
  auto ramp = [](double t, double a, double b) {
    const double s = std::clamp((t - a) / (b - a), 0.0, 1.0);
    return s * s * s * (10 - 15 * s + 6 * s * s);
  };
  std::mt19937 rng(1);
  auto noise = [&] { return 0.017 * (2.0 * static_cast<double>(rng()) / 4294967295.0 - 1.0); };
  SourceMotion motion;
  motion.origin = "noisy waving";
  motion.joints = {"shoulder", "elbow"};
  motion.positions.resize(481, 2);
  for (int k = 0; k <= 480; ++k) {
    const double t = k / 120.0, e = ramp(t, 0.3, 1.0) - ramp(t, 3.0, 3.7);
    motion.times.push_back(t);
    motion.positions(k, 0) = 1.1 * e + noise();
    motion.positions(k, 1) = 0.5 + e * (0.2 + 0.45 * std::sin(M_PI * (t - 1))) + noise();
  }
  MorphConfig config = loadMorphConfig("paper_arm");
  config.source_smoothing_hz = 5.0;
  config.taut_strings = false;  // the records' claim, on the unconstrained problem (its optimum pushes)
  const MorphProblem problem = buildMorphProblem(config, motion);
  auto solve = [&](double refinement, double direction_refinement) {
    SolverOptions options = config.options;
    options.state_integration.record_refinement = refinement;
    options.direction_integration.record_refinement = direction_refinement;
    return ProntoSolver(problem, options).solve(
        constantTrajectory(problem.start_time, problem.end_time, problem.initial_state, Vector::Zero(2)));
  };
  ASSERT_GT(SolverOptions().state_integration.record_refinement, 0.0) << "refinement is the default";
  ASSERT_GT(SolverOptions().direction_integration.record_refinement, 0.0) << "for the direction too";
  const double by_default = SolverOptions().state_integration.record_refinement;
  const SolverResult refined = solve(by_default, by_default);
  EXPECT_TRUE(refined.converged()) << refined.message;
  EXPECT_LE(refined.iterations, 20);
  const SolverResult grid_only = solve(0.0, 0.0);
  EXPECT_FALSE(grid_only.converged()) << "the grid-only records no longer stall here: is this test still needed?";
  const SolverResult iterates_on_grid = solve(0.0, by_default);
  EXPECT_TRUE(iterates_on_grid.converged()) << iterates_on_grid.message;
  EXPECT_LE(iterates_on_grid.iterations, 20);
  std::printf("iterations: refined %d, grid only %d (%s), iterates on the grid %d\n", refined.iterations,
              grid_only.iterations, toString(grid_only.status), iterates_on_grid.iterations);
  // (Where it stalls depends on the path: 5 % above the optimum when the descent pass
  // kept (P, r), 6e-6 of it with the gains' spline; refined: 14 iterations, converged.)
}

TEST(Solver, AMotionTheArmCannotDoGivesAnAdmissibleTrajectoryAndSaysWhere) {
  // The elbow jumps by 1 rad at t = 1 s: no marionette follows a step. The result stays
  // admissible, the cost falls, and the report names intervals around the jump.
  SourceMotion step;
  step.origin = "step";
  step.joints = {"shoulder", "elbow"};
  for (int k = 0; k <= 200; ++k) step.times.push_back(0.01 * k);
  step.positions.resize(201, 2);
  for (int k = 0; k <= 200; ++k) step.positions.row(k) << 0.0, (k < 100 ? 0.5 : 1.5);
  const MorphConfig config = loadMorphConfig("paper_arm");
  const MorphProblem problem = buildMorphProblem(config, step);
  SolverOptions options = config.options;
  options.max_iterations = 25;
  ProntoSolver solver(problem, options);
  const SolverResult result = solver.solve(constantTrajectory(problem.start_time, problem.end_time,
                                                              problem.initial_state, Vector::Zero(2)));
  ASSERT_FALSE(result.history.empty());
  // (Within each phase: its strings push, and the barrier phases have objectives of their own.)
  for (size_t i = 1; i < result.history.size(); ++i) {
    if (result.history[i].barrier_phase == result.history[i - 1].barrier_phase) {
      EXPECT_LE(result.history[i].cost, result.history[i - 1].cost) << result.history[i].iteration;
    }
  }
  const SampledResult s = sampleResult(problem, result.trajectory);
  EXPECT_LT(s.max_loop_residual, 1e-9);
  const auto& elbow = s.off_track_intervals[1];
  ASSERT_FALSE(elbow.empty()) << "the jump was followed?";
  // Off track around the jump (the arm may pass the new value right at it, anticipating).
  bool near_jump = false;
  for (const auto& [a, b] : elbow) near_jump |= a <= 1.1 && b >= 0.9;
  EXPECT_TRUE(near_jump) << "the off-track report misses the jump at 1 s";
  EXPECT_GT(s.max_position_error[1], 0.1);
}

TEST(Solver, AMotionThatHoldsTheRestPoseOrMovesBelowTheTolerancesConvergesAtOnce) {
  // A source that holds the arm's rest pose (a "hold still" clip) has a cost at round-off
  // (about 1e-32), and one that moves by 1e-7 rad a cost of a few 1e-12: below what a
  // descent step integrated at the LQ solves' absolute tolerance (1e-6) can resolve. A
  // relative test on Dh.zeta chased noise there (the rest clip ended line_search_failed,
  // blaming the regulator; the 1e-7 rad one after 2 iterations): converged, and said why.
  // A motion just above that floor (1e-4 rad) is still optimized.
  for (const double amplitude : {0.0, 1e-7, 1e-4}) {
    SourceMotion motion;
    motion.origin = "hold";
    motion.joints = {"shoulder", "elbow"};
    motion.positions.resize(501, 2);
    for (int k = 0; k <= 500; ++k) {
      motion.times.push_back(0.01 * k);
      motion.positions.row(k) << amplitude * std::sin(0.01 * k), 0.5;
    }
    const MorphConfig config = loadMorphConfig("paper_arm");
    const MorphProblem problem = buildMorphProblem(config, motion);
    const SolverResult r = ProntoSolver(problem, config.options)
                               .solve(constantTrajectory(problem.start_time, problem.end_time, problem.initial_state,
                                                         Vector::Zero(2)));
    SCOPED_TRACE("amplitude " + std::to_string(amplitude));
    ASSERT_EQ(r.status, SolverStatus::kConverged) << r.message;
    const bool floor_case = amplitude < 1e-6;
    EXPECT_EQ(r.message.find("below what a descent step resolves") != std::string::npos, floor_case) << r.message;
    EXPECT_EQ(r.message.find("not resampled"), std::string::npos) << r.message;
    if (floor_case) {
      EXPECT_EQ(r.iterations, 0);
      EXPECT_LT(r.cost, 1e-10);
    } else {
      EXPECT_GT(r.iterations, 0);
      EXPECT_LT(r.cost, 0.1 * r.history.front().cost) << "the 1e-4 rad motion was not optimized";
    }
    EXPECT_LT(sampleResult(problem, r.trajectory).max_loop_residual, 1e-9);
  }
}

}  // namespace
}  // namespace marionette_morph
