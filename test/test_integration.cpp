// The CVODES integrator and the dense trajectories it records.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <random>

#include "marionette_morph/core/cubic_spline.hpp"
#include "marionette_morph/core/lyapunov.hpp"
#include "marionette_morph/integration/ode.hpp"
#include "marionette_morph/pronto/lq_solvers.hpp"

namespace marionette_morph {
namespace {

/// x'' = -w^2 x as a first-order system, with the quadrature of x^2.
class Oscillator : public OdeSystem {
 public:
  explicit Oscillator(double w) : w_(w) {}
  int dimension() const override { return 2; }
  bool rhs(double, const Vector& y, Vector& ydot) override {
    ydot.resize(2);
    ydot << y[1], -w_ * w_ * y[0];
    return true;
  }
  bool hasJacobian() const override { return true; }
  bool jacobian(double, const Vector&, Eigen::Ref<Matrix> j) override {
    j << 0, 1, -w_ * w_, 0;
    return true;
  }
  int quadratureDimension() const override { return 1; }
  bool quadrature(double, const Vector& y, Vector& q) override {
    q.resize(1);
    q[0] = y[0] * y[0];
    return true;
  }
  void onStep(double t, const Vector&, bool on_grid) override {
    if (on_grid) grid_hits.push_back(t);
  }
  std::vector<double> grid_hits;

 private:
  double w_;
};

std::vector<double> grid(double t0, double t1, double dt) {
  std::vector<double> g;
  for (double t = t0; t <= t1 + 1e-12; t += dt) g.push_back(t);
  return g;
}

TEST(Cvodes, ForwardSolutionQuadratureAndDenseOutputMatchTheExactSolution) {
  for (const bool explicit_rk : {false, true}) {  // BDF, and ARKODE's explicit Runge-Kutta
    SCOPED_TRACE(explicit_rk ? "explicit Runge-Kutta" : "BDF");
    const double w = 2.0 * M_PI;
    Oscillator osc(w);
    CvodesIntegrator integrator;
    IntegratorSettings s;
    s.explicit_runge_kutta = explicit_rk;
    DenseTrajectory record;
    const IntegrationOutcome out = integrator.integrate(osc, 0.0, 2.0, Eigen::Vector2d(1.0, 0.0), grid(0, 2, 0.1), s, &record);
    ASSERT_TRUE(out.ok()) << out.message;
    EXPECT_NEAR(out.final_state[0], std::cos(w * 2.0), 1e-6);
    EXPECT_NEAR(out.quadrature[0], 1.0 + std::sin(4 * w) / (4 * w), 1e-6);  // integral of cos^2 over [0, 2]
    for (double t = 0.0; t <= 2.0; t += 0.0137) {
      Vector y(2), yd(2);
      record.evaluate(t, y, yd);
      EXPECT_NEAR(y[0], std::cos(w * t), 1e-6) << t;
      EXPECT_NEAR(yd[0], -w * std::sin(w * t), 1e-4) << t;
    }
    // Every grid time is reported and is a knot of the record.
    EXPECT_EQ(osc.grid_hits.size(), 21u);
    for (double g : grid(0, 2, 0.1))
      EXPECT_TRUE(std::any_of(record.times().begin(), record.times().end(), [&](double t) { return std::abs(t - g) < 1e-12; }));
  }
}

/// A slow state (y' = -y) with a quadrature of a narrow pulse: the state alone would
/// let CVODES take steps far longer than the pulse.
class QuietStateBusyIntegrand : public OdeSystem {
 public:
  int dimension() const override { return 1; }
  bool rhs(double, const Vector& y, Vector& ydot) override {
    ydot = -y;
    return true;
  }
  int quadratureDimension() const override { return 1; }
  bool quadrature(double t, const Vector& y, Vector& q) override {
    q.resize(1);
    q[0] = y[0] + std::exp(-0.5 * std::pow((t - 3.3) / 0.01, 2));  // pulse: area 0.01 sqrt(2 pi)
    return true;
  }
};

/// The oscillator with its quadrature computed with the right-hand side
/// (OdeSystem::quadratureWithRhs), counting which way it was asked for.
class FusedOscillator : public Oscillator {
 public:
  using Oscillator::Oscillator;
  bool quadratureWithRhs() const override { return true; }
  bool rhsWithQuadrature(double t, const Vector& y, Vector& ydot, Vector& q) override {
    ++fused_calls;
    return rhs(t, y, ydot) && Oscillator::quadrature(t, y, q);
  }
  bool quadrature(double t, const Vector& y, Vector& q) override {
    ++separate_calls;
    return Oscillator::quadrature(t, y, q);
  }
  int fused_calls = 0, separate_calls = 0;
};

TEST(Cvodes, QuadraturesComputedWithTheRightHandSideRideInTheStateOfBdfAndRungeKutta) {
  // With quadrature_with_rhs, BDF (dense) and explicit Runge-Kutta integrate them as
  // state components: the same solution, integral and record as the separate quadrature,
  // and quadrature() is never called. Adams keeps them as CVODES quadratures, and so
  // does every method without the setting.
  const double w = 2.0 * M_PI;
  for (const int method : {0, 1, 2}) {  // BDF, explicit Runge-Kutta, Adams
    SCOPED_TRACE(method == 0 ? "BDF" : method == 1 ? "explicit Runge-Kutta" : "Adams");
    FusedOscillator osc(w);
    CvodesIntegrator integrator;
    IntegratorSettings s;
    s.explicit_runge_kutta = method == 1;
    s.stiff = method != 2;
    s.quadrature_with_rhs = true;
    DenseTrajectory record;
    const IntegrationOutcome out = integrator.integrate(osc, 0.0, 2.0, Eigen::Vector2d(1.0, 0.0), grid(0, 2, 0.1), s, &record);
    ASSERT_TRUE(out.ok()) << out.message;
    EXPECT_NEAR(out.final_state[0], std::cos(w * 2.0), 1e-6);
    ASSERT_EQ(out.final_state.size(), 2);
    ASSERT_EQ(out.quadrature.size(), 1);
    EXPECT_NEAR(out.quadrature[0], 1.0 + std::sin(4 * w) / (4 * w), 1e-6);
    ASSERT_EQ(record.dimension(), 2);
    for (double t = 0.0; t <= 2.0; t += 0.0137) {
      Vector y(2), yd(2);
      record.evaluate(t, y, yd);
      EXPECT_NEAR(y[0], std::cos(w * t), 1e-6) << t;
    }
    if (method == 2) {
      EXPECT_GT(osc.separate_calls, 0);
    } else {
      EXPECT_EQ(osc.separate_calls, 0);
      EXPECT_EQ(osc.fused_calls, out.rhs_evaluations);
    }
    FusedOscillator plain(w);
    s.quadrature_with_rhs = false;
    const IntegrationOutcome unfused = integrator.integrate(plain, 0.0, 2.0, Eigen::Vector2d(1.0, 0.0), grid(0, 2, 0.1), s);
    ASSERT_TRUE(unfused.ok()) << unfused.message;
    EXPECT_EQ(plain.fused_calls, 0);
    EXPECT_NEAR(unfused.quadrature[0], out.quadrature[0], 1e-6);
  }
}

/// QuietStateBusyIntegrand with the pulse computed with the right-hand side.
class QuietStateBusyFusedIntegrand : public QuietStateBusyIntegrand {
 public:
  bool quadratureWithRhs() const override { return true; }
  bool rhsWithQuadrature(double t, const Vector& y, Vector& ydot, Vector& q) override {
    return rhs(t, y, ydot) && quadrature(t, y, q);
  }
};

TEST(Cvodes, QuadraturesTakePartInTheStepControl) {
  // As CVODES quadratures and as state components (quadratureWithRhs) alike.
  QuietStateBusyIntegrand separate;
  QuietStateBusyFusedIntegrand fused;
  for (OdeSystem* system : std::initializer_list<OdeSystem*>{&separate, &fused}) {
    SCOPED_TRACE(system == &fused ? "with the right-hand side" : "quadrature");
    CvodesIntegrator integrator;
    IntegratorSettings s;
    s.max_step = 10.0;
    s.quadrature_with_rhs = true;  // (the plain quadrature ignores it)
    const IntegrationOutcome out = integrator.integrate(*system, 0.0, 10.0, Vector::Ones(1), {}, s);
    ASSERT_TRUE(out.ok()) << out.message;
    const double exact = (1.0 - std::exp(-10.0)) + 0.01 * std::sqrt(2.0 * M_PI);
    EXPECT_NEAR(out.quadrature[0], exact, 1e-5 * exact);
    EXPECT_NEAR(out.final_state[0], std::exp(-10.0), 1e-6);
  }
}

TEST(Cvodes, GridOnlyRecordsAndStepsEndingOnTheGrid) {
  const double w = 2.0 * M_PI;
  const std::vector<double> g = grid(0, 2, 0.05);
  CvodesIntegrator integrator;
  // Grid-only record: the knots are exactly the grid, values from the interpolant.
  {
    Oscillator osc(w);
    IntegratorSettings s;
    s.report_every_step = false;
    DenseTrajectory record;
    const IntegrationOutcome out = integrator.integrate(osc, 0.0, 2.0, Eigen::Vector2d(1.0, 0.0), g, s, &record);
    ASSERT_TRUE(out.ok()) << out.message;
    ASSERT_EQ(record.numKnots(), static_cast<int>(g.size()));
    EXPECT_EQ(osc.grid_hits.size(), g.size());
    for (int k = 0; k < record.numKnots(); ++k) {
      EXPECT_NEAR(record.times()[k], g[k], 1e-12);
      EXPECT_NEAR(record.knotValue(k)[0], std::cos(w * g[k]), 1e-6) << g[k];
      EXPECT_NEAR(record.knotDerivative(k)[0], -w * std::sin(w * g[k]), 1e-5) << g[k];
    }
  }
  // Steps ending on the grid: at least one step per grid interval.
  {
    Oscillator osc(w);
    IntegratorSettings free_steps, on_grid;
    on_grid.steps_end_on_grid = true;
    free_steps.max_step = on_grid.max_step = 1.0;
    const IntegrationOutcome a = integrator.integrate(osc, 0.0, 2.0, Eigen::Vector2d(1.0, 0.0), g, free_steps);
    const IntegrationOutcome b = integrator.integrate(osc, 0.0, 2.0, Eigen::Vector2d(1.0, 0.0), g, on_grid);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_GE(b.steps, static_cast<long>(g.size()) - 1);
    EXPECT_NEAR(a.final_state[0], b.final_state[0], 1e-6);
  }
}

/// The oscillator, noting what each report carried.
class ReportingOscillator : public Oscillator {
 public:
  using Oscillator::Oscillator;
  void onStep(double t, const Vector& y, bool on_grid) override {
    ++plain_reports;
    Oscillator::onStep(t, y, on_grid);
  }
  void onRecordedStep(double t, const Vector& y, const Eigen::Ref<const Vector>& ydot, bool) override {
    Vector exact;
    rhs(t, y, exact);
    worst_derivative_error = std::max(worst_derivative_error, (ydot - exact).lpNorm<Eigen::Infinity>());
    reported.push_back(t);
    reported_derivatives.push_back(ydot);
  }
  int plain_reports = 0;
  double worst_derivative_error = 0.0;
  std::vector<double> reported;
  std::vector<Vector> reported_derivatives;
};

TEST(Cvodes, ARecordedIntegrationReportsTheRecordsDerivative) {
  // With a record every report after the initial time comes with the derivative the
  // record keeps there (the interpolant's: y' to the integration's accuracy); without
  // one, only onStep.
  for (const bool explicit_rk : {false, true}) {
    for (const bool every_step : {true, false}) {
      SCOPED_TRACE(std::string(explicit_rk ? "explicit Runge-Kutta" : "BDF") + (every_step ? ", every step" : ", grid"));
      ReportingOscillator osc(2.0 * M_PI);
      CvodesIntegrator integrator;
      IntegratorSettings s;
      s.explicit_runge_kutta = explicit_rk;
      s.report_every_step = every_step;
      s.relative_tolerance = 1e-8;
      DenseTrajectory record;
      ASSERT_TRUE(integrator.integrate(osc, 0.0, 2.0, Eigen::Vector2d(1.0, 0.0), grid(0, 2, 0.1), s, &record).ok());
      EXPECT_EQ(osc.plain_reports, 1);  // the initial time
      ASSERT_EQ(static_cast<int>(osc.reported.size()) + 1, record.numKnots());
      for (int k = 1; k < record.numKnots(); ++k) {
        EXPECT_EQ(osc.reported[k - 1], record.times()[k]);
        EXPECT_EQ((osc.reported_derivatives[k - 1] - record.knotDerivative(k)).lpNorm<Eigen::Infinity>(), 0.0);
      }
      EXPECT_GT(osc.worst_derivative_error, 0.0);  // the interpolant's, not re-evaluated
      EXPECT_LT(osc.worst_derivative_error, 1e-4);
      ReportingOscillator unrecorded(2.0 * M_PI);
      ASSERT_TRUE(integrator.integrate(unrecorded, 0.0, 2.0, Eigen::Vector2d(1.0, 0.0), grid(0, 2, 0.1), s).ok());
      EXPECT_TRUE(unrecorded.reported.empty());
      EXPECT_EQ(unrecorded.plain_reports, static_cast<int>(osc.reported.size()) + 1);
    }
  }
}

TEST(DenseTrajectory, LinearInterpolationRepresentsAPiecewiseLinearFunctionExactly) {
  DenseTrajectory u(1, DenseTrajectory::Interpolation::kLinear);
  const Vector ignored = Vector::Constant(1, 99.0);  // knot derivatives play no part
  u.append(0.0, Vector::Constant(1, 0.0), ignored);
  u.append(1.0, Vector::Constant(1, 2.0), ignored);
  u.append(3.0, Vector::Constant(1, -2.0), ignored);
  Vector y(1), yd(1);
  u.evaluate(0.25, y, yd);
  EXPECT_DOUBLE_EQ(y[0], 0.5);
  EXPECT_DOUBLE_EQ(yd[0], 2.0);
  u.evaluate(2.0, y, yd);
  EXPECT_DOUBLE_EQ(y[0], 0.0);
  EXPECT_DOUBLE_EQ(yd[0], -2.0);
}

TEST(DenseTrajectory, FindSegmentFromAnyHintIsTheSegmentBisectionFinds) {
  // Uneven knots; times inside, on knots, outside and NaN, hints near (the walk) and
  // far (the bisection) from the answer.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> gap(0.001, 0.02), where(-0.05, 1.05);
  std::vector<double> times{0.0};
  while (times.back() < 1.0) times.push_back(times.back() + gap(rng));
  const int n = static_cast<int>(times.size());
  auto bisection = [&](double t) {
    const auto it = std::upper_bound(times.begin(), times.end(), t);
    return std::clamp(static_cast<int>(it - times.begin()) - 1, 0, n - 2);
  };
  std::uniform_int_distribution<int> hint(-3, n + 3);
  for (int trial = 0; trial < 20000; ++trial) {
    const double t = trial % 10 == 0 ? times[trial % n] : where(rng);
    const int h = hint(rng), k = findSegment(times, t, h);
    ASSERT_GE(t, times[k] - (t < times.front() ? 1.0 : 0.0)) << "t " << t << " hint " << h;
    ASSERT_LE(t, times[k + 1] + (t > times.back() ? 1.0 : 0.0)) << "t " << t << " hint " << h;
    if (t < times[k] || t > times[k + 1] || !(t != times[k + 1])) continue;  // ends; shared knots may go either way
    ASSERT_EQ(k, bisection(t)) << "t " << t << " hint " << h;
  }
  EXPECT_EQ(findSegment(times, std::nan(""), n / 2), bisection(std::nan("")));
}

/// y' = cos t + a exp(-((t - tc) / w)^2): a smooth solution with a fast rise (width w)
/// between two grid times. onStep's times are kept.
class NarrowBump : public OdeSystem {
 public:
  static constexpr double kCentre = 0.515, kWidth = 0.002, kHeight = 50.0;
  int dimension() const override { return 1; }
  bool rhs(double t, const Vector&, Vector& ydot) override {
    ydot.resize(1);
    ydot[0] = std::cos(t) + kHeight * std::exp(-std::pow((t - kCentre) / kWidth, 2));
    return true;
  }
  bool hasJacobian() const override { return true; }
  bool jacobian(double, const Vector&, Eigen::Ref<Matrix> j) override {
    j.setZero();
    return true;
  }
  void onStep(double t, const Vector&, bool) override { seen.push_back(t); }
  static double exact(double t) {
    return std::sin(t) + kHeight * kWidth * std::sqrt(M_PI) / 2 * (1 + std::erf((t - kCentre) / kWidth));
  }
  std::vector<double> seen;
};

TEST(Cvodes, RecordRefinementKeepsTheStepEndsWhereTheGridsHermiteMissesTheSolution) {
  const std::vector<double> g = grid(0, 1, 0.01);
  CvodesIntegrator integrator;
  auto worstRecordError = [](const DenseTrajectory& record) {
    double worst = 0.0;
    Vector y(1);
    for (double t = 0.0; t <= 1.0; t += 1e-4) {
      record.evaluate(t, y);
      worst = std::max(worst, std::abs(y[0] - NarrowBump::exact(t)));
    }
    return worst;
  };
  auto run = [&](double refinement, bool every_step, NarrowBump& bump) {
    IntegratorSettings s;
    s.relative_tolerance = 1e-8;
    s.absolute_tolerance = 1e-10;
    s.max_step = 0.004;  // steps inside every grid interval: the smooth ones are not kept
    s.report_every_step = every_step;
    s.record_refinement = refinement;
    DenseTrajectory record;
    const IntegrationOutcome out = integrator.integrate(bump, 0.0, 1.0, Vector::Zero(1), g, s, &record);
    EXPECT_TRUE(out.ok()) << out.message;
    EXPECT_NEAR(out.final_state[0], NarrowBump::exact(1.0), 1e-6);
    return record;
  };
  NarrowBump grid_only, refined, every;
  const DenseTrajectory a = run(0.0, false, grid_only), b = run(3.0, false, refined), c = run(0.0, true, every);
  // The grid alone cannot carry the rise (its Hermite misses by a sizeable part of it).
  ASSERT_EQ(a.numKnots(), static_cast<int>(g.size()));
  EXPECT_GT(worstRecordError(a), 1e-3);
  // Refined: the rise's step ends are kept, as accurate as the every-step record, with
  // far fewer knots (the smooth stretches stay at the grid).
  EXPECT_GT(b.numKnots(), a.numKnots());
  EXPECT_LT(b.numKnots() - a.numKnots(), (c.numKnots() - a.numKnots()) / 2);
  EXPECT_LT(worstRecordError(b), 1e-6);
  EXPECT_LT(worstRecordError(c), 1e-6);
  for (int k = 0; k < b.numKnots(); ++k) {
    const double t = b.times()[k];
    const bool on_grid = std::abs(t - g[std::lround(t / 0.01)]) < 1e-12;
    if (!on_grid) {  // the rise's interval and its neighbours (its tails)
      EXPECT_NEAR(t, NarrowBump::kCentre, 0.02) << "a kept step end away from the rise";
    }
  }
  // onStep saw every recorded knot, in order.
  EXPECT_EQ(refined.seen, b.times());
}

TEST(Cvodes, BackwardIntegrationRecordsInIncreasingTime) {
  for (const bool explicit_rk : {false, true}) {
    Oscillator osc(1.0);
    CvodesIntegrator integrator;
    IntegratorSettings s;
    s.explicit_runge_kutta = explicit_rk;
    DenseTrajectory record;
    const IntegrationOutcome out =
        integrator.integrate(osc, 3.0, 0.0, Eigen::Vector2d(std::cos(3.0), -std::sin(3.0)), {}, s, &record);
    ASSERT_TRUE(out.ok()) << explicit_rk;
    EXPECT_NEAR(out.final_state[0], 1.0, 1e-6);
    EXPECT_DOUBLE_EQ(record.startTime(), 0.0);
    EXPECT_DOUBLE_EQ(record.endTime(), 3.0);
    EXPECT_NEAR(record(1.5)[0], std::cos(1.5), 1e-6);
  }
}

class Exploding : public OdeSystem {
 public:
  int dimension() const override { return 1; }
  bool rhs(double, const Vector& y, Vector& ydot) override {
    ydot = y.cwiseAbs2();  // blows up at t = 1 from y(0) = 1
    return true;
  }
};

TEST(Cvodes, BlowUpIsAFailureWithAReasonNotACrash) {
  for (const bool explicit_rk : {false, true}) {
    Exploding e;
    CvodesIntegrator integrator;
    IntegratorSettings s;
    s.blow_up_bound = 1e3;
    s.explicit_runge_kutta = explicit_rk;
    const IntegrationOutcome out = integrator.integrate(e, 0.0, 2.0, Vector::Ones(1), {}, s);
    EXPECT_EQ(out.status, IntegrationStatus::kFailed) << explicit_rk;
    EXPECT_NE(out.message.find("blow-up"), std::string::npos) << out.message;
    EXPECT_LT(out.time_reached, 1.0);
  }
}

TEST(Cvodes, TooManyStepsIsAFailure) {
  Oscillator osc(1.0);
  CvodesIntegrator integrator;
  IntegratorSettings s;
  s.max_steps_per_second = 0.5;  // 50 steps over 100 s
  const IntegrationOutcome out = integrator.integrate(osc, 0.0, 100.0, Eigen::Vector2d(1, 0), {}, s);
  EXPECT_EQ(out.status, IntegrationStatus::kFailed);
  EXPECT_NE(out.message.find("steps"), std::string::npos) << out.message;
}

/// y' = -k(t) y with k = 2000/s on [stiff_from, stiff_to] and 1/s elsewhere: under Adams
/// (no linear algebra) its steps are limited by stability, so nearly all come there.
class LocallyStiff : public OdeSystem {
 public:
  LocallyStiff(double stiff_from, double stiff_to) : from_(stiff_from), to_(stiff_to) {}
  int dimension() const override { return 1; }
  bool rhs(double t, const Vector& y, Vector& ydot) override {
    ydot = -(t >= from_ && t <= to_ ? 2000.0 : 1.0) * y;
    return true;
  }

 private:
  double from_, to_;
};

TEST(Cvodes, AProratedBudgetStopsASolutionThatSpendsItsStepsEarly) {
  LocallyStiff system(0.0, 0.3);
  CvodesIntegrator integrator;
  IntegratorSettings s;
  s.stiff = false;
  const IntegrationOutcome full = integrator.integrate(system, 0.0, 1.0, Vector::Ones(1), {}, s);
  ASSERT_TRUE(full.ok()) << full.message;
  // The whole budget from the start: the solution's own step count (plus 10 %) is enough.
  s.max_steps = static_cast<long>(1.1 * full.steps);
  ASSERT_TRUE(integrator.integrate(system, 0.0, 1.0, Vector::Ones(1), {}, s).ok());
  // Prorated (20 % from the start): by t = 0.3 only 1.1 * (0.2 + 0.8 * 0.3) = 48 % of
  // it, while the solution has then spent nearly all its steps.
  s.prorated_budget_floor = 0.2;
  const IntegrationOutcome prorated = integrator.integrate(system, 0.0, 1.0, Vector::Ones(1), {}, s);
  EXPECT_EQ(prorated.status, IntegrationStatus::kFailed);
  EXPECT_LT(prorated.time_reached, 0.3);
  EXPECT_LT(prorated.steps, full.steps * 0.6);
  EXPECT_NE(prorated.message.find("in proportion"), std::string::npos) << prorated.message;
  // The same stiffness at the end: the budget is there when the steps are needed.
  LocallyStiff late(0.7, 1.0);
  s.prorated_budget_floor = 1.0;
  s.max_steps = 0;
  const IntegrationOutcome late_full = integrator.integrate(late, 0.0, 1.0, Vector::Ones(1), {}, s);
  ASSERT_TRUE(late_full.ok()) << late_full.message;
  s.max_steps = static_cast<long>(1.1 * late_full.steps);
  s.prorated_budget_floor = 0.2;
  const IntegrationOutcome late_prorated = integrator.integrate(late, 0.0, 1.0, Vector::Ones(1), {}, s);
  EXPECT_TRUE(late_prorated.ok()) << late_prorated.message;
}

TEST(Cvodes, ASetCancelFlagStopsTheIntegration) {
  for (const bool explicit_rk : {false, true}) {
    Oscillator osc(1.0);
    CvodesIntegrator integrator;
    IntegratorSettings s;
    s.explicit_runge_kutta = explicit_rk;
    std::atomic<bool> cancel{true};
    const IntegrationOutcome out = integrator.integrate(osc, 0.0, 100.0, Eigen::Vector2d(1, 0), {}, s, nullptr, &cancel);
    EXPECT_EQ(out.status, IntegrationStatus::kCancelled) << explicit_rk;
  }
}

// --- ARKODE's explicit Runge-Kutta (IntegratorSettings::explicit_runge_kutta) ---

/// A damped oscillator driven by an input linear between grid samples (set at each grid
/// time, as the sampled-input projection does): the right-hand side has a kink at every
/// grid time.
class SampledDrive : public OdeSystem {
 public:
  explicit SampledDrive(std::vector<double> grid) : grid_(std::move(grid)) {}
  int dimension() const override { return 2; }
  static double sample(double t) { return std::sin(3.0 * t) + 0.5 * std::cos(11.0 * t); }
  bool rhs(double t, const Vector& y, Vector& ydot) override {
    const double s = std::clamp((t - t_k_) / (t_next_ - t_k_), 0.0, 1.0);
    ydot.resize(2);
    ydot << y[1], -40.0 * y[0] - 0.5 * y[1] + (1.0 - s) * u_k_ + s * u_next_;
    return true;
  }
  bool hasJacobian() const override { return true; }
  bool jacobian(double, const Vector&, Eigen::Ref<Matrix> j) override {
    j << 0, 1, -40.0, -0.5;
    return true;
  }
  void onStep(double t, const Vector&, bool on_grid) override {
    if (!on_grid) return;
    const auto next = std::upper_bound(grid_.begin(), grid_.end(), t + 1e-12);
    t_k_ = t;
    u_k_ = sample(t);
    t_next_ = next == grid_.end() ? t + 1.0 : *next;
    u_next_ = next == grid_.end() ? u_k_ : sample(t_next_);
  }

 private:
  std::vector<double> grid_;
  double t_k_ = 0.0, t_next_ = 1.0, u_k_ = 0.0, u_next_ = 0.0;
};

/// A closed loop with fast and slow, real and oscillatory modes: eigenvalues -1, -3 +- 5i,
/// -400 and -2000 +- 300i, mixed by a random similarity (not normal).
Matrix stiffClosedLoop(int n, std::mt19937& rng) {
  Matrix d = Matrix::Zero(n, n);
  const double real[] = {-1.0, -3.0, -400.0, -2000.0};
  const double imag[] = {0.0, 5.0, 0.0, 300.0};
  for (int i = 0, k = 0; i < n; ++k) {
    const double re = real[k % 4], im = imag[k % 4];
    if (im != 0.0 && i + 1 < n) {
      d.block<2, 2>(i, i) << re, im, -im, re;
      i += 2;
    } else {
      d(i, i) = re;
      i += 1;
    }
  }
  std::normal_distribution<double> normal;
  Matrix v(n, n);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) v(i, j) = (i == j ? 2.0 : 0.0) + 0.3 * normal(rng);
  return v * d * v.inverse();
}

TEST(LyapunovNewton, SolvesTheShiftedLyapunovAndTransposedSystemsForAnyGamma) {
  std::mt19937 rng(7);
  std::normal_distribution<double> normal;
  const int n = 13;
  const Matrix acl = stiffClosedLoop(n, rng);
  LyapunovNewtonSolver solver;
  ASSERT_TRUE(solver.factor(acl));
  Matrix c(n, n);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) c(i, j) = normal(rng);
  c = (c + c.transpose()).eval();
  Vector b(n);
  for (int i = 0; i < n; ++i) b[i] = normal(rng);
  // Backward steps (gamma < 0) as a Riccati pass takes, forward ones, long and short.
  for (const double gamma : {-0.3, -1e-3, 1e-5, 2e-4}) {
    Matrix x = c;
    ASSERT_TRUE(solver.solveLyapunov(gamma, x)) << gamma;
    Matrix xg = gamma * acl;
    xg.diagonal().array() += 0.5;
    const Matrix residual = xg.transpose() * x + x * xg - c;
    EXPECT_LT(residual.cwiseAbs().maxCoeff(), 1e-10 * c.cwiseAbs().maxCoeff()) << gamma;
    EXPECT_LT((x - x.transpose()).cwiseAbs().maxCoeff(), 1e-12 * x.cwiseAbs().maxCoeff());
    Vector y = b;
    ASSERT_TRUE(solver.solveShiftedTranspose(gamma, y)) << gamma;
    const Vector shifted = y + gamma * (acl.transpose() * y) - b;
    EXPECT_LT(shifted.cwiseAbs().maxCoeff(), 1e-10 * b.cwiseAbs().maxCoeff()) << gamma;
  }
}

/// The Lyapunov differential equation P' = -(Acl' P + P Acl + Q), P(T) = 0 (a Riccati
/// equation's linear part), backward in packed form, with a stiff constant Acl: with
/// `structured`, its Newton systems are solved by Bartels-Stewart.
class StiffLyapunov : public OdeSystem {
 public:
  StiffLyapunov(Matrix acl, bool structured) : acl_(std::move(acl)), structured_(structured) {
    const int n = static_cast<int>(acl_.rows());
    q_ = Matrix::Identity(n, n);
    p_.resize(n, n);
  }
  int dimension() const override { return static_cast<int>(acl_.rows() * (acl_.rows() + 1) / 2); }
  bool rhs(double, const Vector& y, Vector& ydot) override {
    unpackSymmetric(y, p_);
    ydot.resize(y.size());
    packSymmetric(-(acl_.transpose() * p_ + p_ * acl_ + q_), ydot);
    return true;
  }
  bool hasNewtonSolver() const override { return structured_; }
  bool setupNewton(double, const Vector&) override {
    ++setups;
    return solver_.factor(acl_);
  }
  bool solveNewton(double gamma, Vector& b) override {
    unpackSymmetric(b, p_);
    if (!solver_.solveLyapunov(gamma, p_)) return false;
    packSymmetric(p_, b);
    return true;
  }
  int setups = 0;

 private:
  Matrix acl_, q_, p_;
  bool structured_;
  LyapunovNewtonSolver solver_;
};

TEST(Cvodes, AStructuredNewtonSolverGivesBdfsSolutionInItsStepsWhereAdamsIsLimitedByStability) {
  std::mt19937 rng(3);
  const int n = 6;  // 21 packed unknowns: the dense LU is the reference
  const Matrix acl = stiffClosedLoop(n, rng);
  CvodesIntegrator integrator;
  IntegratorSettings s{1e-8, 1e-10, 0.05, 200000, 1e12};
  const Vector zero = Vector::Zero(n * (n + 1) / 2);
  StiffLyapunov dense(acl, false), structured(acl, true), adams(acl, false);
  const IntegrationOutcome by_lu = integrator.integrate(dense, 2.0, 0.0, zero, {}, s);
  IntegratorSettings with_structure = s;
  with_structure.structured_newton = true;
  const IntegrationOutcome by_structure = integrator.integrate(structured, 2.0, 0.0, zero, {}, with_structure);
  IntegratorSettings nonstiff = s;
  nonstiff.stiff = false;
  const IntegrationOutcome by_adams = integrator.integrate(adams, 2.0, 0.0, zero, {}, nonstiff);
  ASSERT_TRUE(by_lu.ok()) << by_lu.message;
  ASSERT_TRUE(by_structure.ok()) << by_structure.message;
  ASSERT_TRUE(by_adams.ok()) << by_adams.message;
  EXPECT_GT(structured.setups, 0);  // the structured solver was the one used
  // The same solution (to the tolerances), in about the steps of the dense BDF.
  const double scale = by_lu.final_state.cwiseAbs().maxCoeff();
  EXPECT_LT((by_structure.final_state - by_lu.final_state).cwiseAbs().maxCoeff(), 1e-5 * scale);
  EXPECT_LT((by_adams.final_state - by_lu.final_state).cwiseAbs().maxCoeff(), 1e-5 * scale);
  EXPECT_LT(by_structure.steps, 2 * by_lu.steps);
  EXPECT_LT(5 * by_structure.steps, by_adams.steps);  // Adams: steps of ~1/|l_max|
}

TEST(ExplicitRungeKutta, FollowsALawThatChangesAtTheGridInFewerStepsThanBdf) {
  const std::vector<double> g = grid(0, 3, 0.01);
  CvodesIntegrator integrator;
  auto run = [&](IntegratorSettings s, DenseTrajectory* record) {
    s.steps_end_on_grid = true;
    SampledDrive drive(g);
    return integrator.integrate(drive, 0.0, 3.0, Eigen::Vector2d(0.1, 0.0), g, s, record);
  };
  IntegratorSettings oracle{1e-12, 1e-14, 0.01, 1e6, 1e6};
  IntegratorSettings bdf{1e-7, 1e-9, 0.01, 20000, 1e4}, erk = bdf;
  erk.explicit_runge_kutta = true;
  DenseTrajectory exact, record;
  const IntegrationOutcome reference = run(oracle, &exact), b = run(bdf, nullptr), e = run(erk, &record);
  ASSERT_TRUE(reference.ok() && b.ok() && e.ok()) << reference.message << b.message << e.message;
  double worst = 0.0;
  for (double t : g) worst = std::max(worst, (record(t) - exact(t)).lpNorm<Eigen::Infinity>());
  EXPECT_LT(worst, 1e-6);
  EXPECT_NEAR(e.final_state[0], reference.final_state[0], 1e-6);
  // One-step restarts at the kinks: fewer steps than BDF, whose history spans them.
  EXPECT_LT(e.steps, b.steps);
  std::printf("steps over 300 kinks: explicit RK %ld, BDF %ld; worst error %.2e\n", e.steps, b.steps, worst);
}

/// A radial growth r' = 0.3 r that the projection onto the unit circle removes, and a
/// rotation at 2 r^2 rad/s: the angle tells whether the integration went on from the
/// projected states.
class DriftingRotation : public OdeSystem {
 public:
  int dimension() const override { return 2; }
  bool rhs(double, const Vector& y, Vector& ydot) override {
    const double rate = 2.0 * y.squaredNorm();
    ydot.resize(2);
    ydot << -rate * y[1] + 0.3 * y[0], rate * y[0] + 0.3 * y[1];
    return true;
  }
  bool hasProjection() const override { return true; }
  bool project(double, Vector& y) override {
    y /= y.norm();
    return true;
  }
};

TEST(ExplicitRungeKutta, ProjectsOntoTheManifoldAtTheGridTimes) {
  const std::vector<double> g = grid(0, 2, 0.05);
  CvodesIntegrator integrator;
  IntegratorSettings s;
  s.explicit_runge_kutta = true;
  s.steps_end_on_grid = true;
  DriftingRotation system;
  DenseTrajectory record;
  const IntegrationOutcome out = integrator.integrate(system, 0.0, 2.0, Eigen::Vector2d(1.0, 0.0), g, s, &record);
  ASSERT_TRUE(out.ok()) << out.message;
  for (double t : g) EXPECT_NEAR(record(t).norm(), 1.0, 1e-14) << t;
  // From r = 1 at each grid time, r = exp(0.3 tau) and each 50 ms turns the angle by
  // 2 (exp(0.6 * 0.05) - 1) / 0.6 (unprojected: 2 (exp(1.2) - 1) / 0.6 = 7.7 rad in all).
  const double angle = 40 * 2.0 * (std::exp(0.6 * 0.05) - 1.0) / 0.6;
  EXPECT_NEAR(out.final_state[0], std::cos(angle), 1e-6);
  EXPECT_NEAR(out.final_state[1], std::sin(angle), 1e-6);
}

TEST(CubicSplineTest, ReproducesCubicsWithTheirDerivatives) {
  std::vector<double> t{0.0, 0.3, 0.5, 1.1, 1.6, 2.0};
  auto f = [](double s) { return 1.0 - 2.0 * s + 0.5 * s * s + 0.25 * s * s * s; };
  Matrix values(1, t.size());
  for (size_t k = 0; k < t.size(); ++k) values(0, k) = f(t[k]);
  const CubicSpline spline(t, values);
  for (double s = 0.0; s <= 2.0; s += 0.07) {
    Vector v, d1, d2;
    spline.evaluate(s, &v, &d1, &d2);
    EXPECT_NEAR(v[0], f(s), 1e-12);
    EXPECT_NEAR(d1[0], -2.0 + s + 0.75 * s * s, 1e-11);
    EXPECT_NEAR(d2[0], 1.0 + 1.5 * s, 1e-10);
  }
  EXPECT_THROW(CubicSpline({0.0, 0.0, 1.0}, Matrix::Zero(1, 3)), MorphError);
}

TEST(CubicSplineTest, SolvesItsDefiningEquationsOnRandomSamples) {
  // The spline's defining equations, checked on random uneven samples of two channels
  // with the second derivatives M_k it reports at the samples: interpolation; continuity
  // of the first derivative, h_(k-1) M_(k-1) + 2 (h_(k-1) + h_k) M_k + h_k M_(k+1) =
  // 6 (slope_k - slope_(k-1)); not-a-knot ends (the third derivative continuous at the
  // second and last-but-one samples), natural ends (M = 0) for three samples.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> step(0.01, 0.2), value(-1.0, 1.0);
  for (const int n : {3, 4, 5, 9, 200}) {
    std::vector<double> t{0.0};
    for (int k = 1; k < n; ++k) t.push_back(t.back() + step(rng));
    Matrix values(2, n);
    for (int k = 0; k < n; ++k) values.col(k) << value(rng), 100.0 * value(rng);
    const CubicSpline spline(t, values);
    Matrix m(2, n);
    Vector v, d2;
    for (int k = 0; k < n; ++k) {
      spline.evaluate(t[k], &v, nullptr, &d2);
      m.col(k) = d2;
      EXPECT_LT((v - values.col(k)).norm(), 1e-12 * (1.0 + values.col(k).norm())) << "n " << n << " sample " << k;
    }
    auto h = [&](int k) { return t[k + 1] - t[k]; };
    auto slope = [&](int k) { return Vector((values.col(k + 1) - values.col(k)) / h(k)); };
    const double scale = m.cwiseAbs().maxCoeff() * 0.4 + 1.0;
    for (int k = 1; k + 1 < n; ++k) {
      const Vector lhs = h(k - 1) * m.col(k - 1) + 2.0 * (h(k - 1) + h(k)) * m.col(k) + h(k) * m.col(k + 1);
      EXPECT_LT((lhs - 6.0 * (slope(k) - slope(k - 1))).norm(), 1e-10 * scale) << "n " << n << " sample " << k;
    }
    if (n == 3) {
      EXPECT_LT(m.col(0).norm() + m.col(2).norm(), 1e-10 * scale);
    } else {
      auto third = [&](int k) { return Vector((m.col(k + 1) - m.col(k)) / h(k)); };
      EXPECT_LT((third(0) - third(1)).norm(), 1e-9 * scale / h(0)) << "n " << n;
      EXPECT_LT((third(n - 3) - third(n - 2)).norm(), 1e-9 * scale / h(n - 2)) << "n " << n;
    }
  }
}

}  // namespace
}  // namespace marionette_morph
