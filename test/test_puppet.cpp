// The puppet on motion capture: short windows of both shipped recordings converge to
// the puppet's tolerance, admissible, with bounded string forces; the optimizer's
// puppet mechanisms (conjugate directions, the entrance, the chain guard) each checked
// against what they claim.
#include <gtest/gtest.h>

#include <cmath>

#include "marionette_morph/io/model_file.hpp"
#include "marionette_morph/io/morph_job.hpp"
#include "marionette_morph/mapping/source_map.hpp"
#include "marionette_morph/pronto/cost.hpp"
#include "marionette_morph/pronto/lq_solvers.hpp"
#include "marionette_morph/pronto/projection.hpp"
#include "marionette_morph/pronto/solver.hpp"
#include "test_helpers.hpp"

namespace marionette_morph {
namespace {

struct PuppetWindow {
  PuppetWindow(const std::string& file, double start, double duration)
      : problem(buildMorphProblem(config, readSourceMotion(testing::packagePath("data/mocap/" + file),
                                                           defaultConfigPath("puppet"), {start, duration}))),
        initial(constantTrajectory(problem.start_time, problem.end_time, problem.initial_state,
                                   Vector::Zero(problem.model->numInput()))) {}
  MorphConfig config = loadMorphConfig("puppet");
  MorphProblem problem;
  TrajectoryPair initial;
};

TEST(Puppet, TheFirstTwoSecondsOfEachRecordingConverge) {
  for (const char* file : {"cmu-01_01.bvh", "cmu-05_12.bvh"}) {
    PuppetWindow w(file, 0.0, 2.0);
    const SolverResult r = ProntoSolver(w.problem, w.config.options).solve(w.initial);
    ASSERT_EQ(r.status, SolverStatus::kConverged) << file << ": " << r.message;
    EXPECT_LE(r.iterations, w.config.options.max_iterations);
    EXPECT_LE(std::abs(r.history.back().descent), w.config.options.tolerance * r.history.back().cost) << file;
    const SampledResult s = sampleResult(w.problem, r.trajectory);
    EXPECT_LT(s.max_loop_residual, 1e-9) << file;
    // The strings' effort keeps their forces those of a 16 kg puppet, not of rods.
    EXPECT_LT(s.tensions.cwiseAbs().maxCoeff(), 500.0) << file;
    // What the eye sees: every limb within 45 degrees of the actor's and the pelvis
    // within 0.6 m at worst, over the window (all of it the puppet's entrance:
    // config/puppet.yaml's lead_in).
    for (int b = 0; b < static_cast<int>(s.orientation_bodies.size()); ++b)
      EXPECT_LT(s.max_orientation_error[b], 45.0 * M_PI / 180.0) << file << " " << s.orientation_bodies[b];
    ASSERT_FALSE(s.tracked_points.empty());
    EXPECT_EQ(s.tracked_points[0], "pelvis");
    EXPECT_LT(s.max_point_error[0], 0.6) << file;
    std::printf("%s, 0-2 s: %d iterations, cost %.6g, %.2f s\n", file, r.iterations, r.cost, r.wall_time_s);
  }
}

TEST(Puppet, ConjugateDirectionsAreWhatTheirDescentDerivativeSays) {
  // A conjugate direction is a sum of LQ directions about different iterates: its
  // Dh.zeta comes from descentDerivative's quadrature, which must be the projected
  // cost's derivative along it (checked on the steepest direction, whose forward pass
  // gives it exactly, and by a finite difference of the projected cost).
  PuppetWindow w("cmu-05_12.bvh", 1.0, 0.5);
  SolverOptions options = w.config.options;
  options.max_iterations = 1;  // an iterate far from the optimum
  const SolverResult r = ProntoSolver(w.problem, options).solve(w.initial);
  ASSERT_GE(r.iterations, 1) << r.message;
  CvodesIntegrator integrator;
  LocalModel local(w.problem, r.trajectory);
  FeedbackGain regulator;
  ASSERT_TRUE(solveRegulator(local, options, integrator, regulator, nullptr).ok);
  DescentDirection d;
  // The direction's pass tight: at the puppet's own 1e-4 its quadrature and the record's
  // differ by that pass's integration error (1.9e-3 of Dh.zeta in a build whose rounding
  // differs), which is not what is checked here.
  SolverOptions direction_options = options;
  direction_options.direction_integration.relative_tolerance = 1e-8;
  direction_options.direction_integration.absolute_tolerance = 1e-10;
  ASSERT_TRUE(solveDescent(local, false, direction_options, integrator, d, nullptr).ok);
  ASSERT_LT(d.descent, 0.0);
  std::printf("steepest Dh.zeta %.9e, the record's quadrature %.9e\n", d.descent, descentDerivative(local, d.z, d.v));
  EXPECT_NEAR(descentDerivative(local, d.z, d.v), d.descent, 1e-3 * std::abs(d.descent));
  const Curve base{&r.trajectory.x, &r.trajectory.u};
  SolverOptions tight = options;
  tight.state_integration.relative_tolerance = 1e-10;
  tight.state_integration.absolute_tolerance = 1e-12;
  const ProjectionOutcome here = project(w.problem, base, &regulator, tight, integrator, nullptr);
  ASSERT_TRUE(here.ok) << here.message;
  // The step long enough for the projections' noise: at 1e-10 their costs (0.848 here)
  // scatter by about 1e-8 (the string effort's integrand rides in the state, taken at
  // each Newton iterate's right-hand side, not at the corrected state), 4 % of the
  // difference at 1e-4; the second-order part at 1e-3 is 5e-4 of it.
  const double gamma = 1e-3;
  const Curve along{&r.trajectory.x, &r.trajectory.u, &d.z, &d.v, gamma};
  const ProjectionOutcome trial = project(w.problem, along, &regulator, tight, integrator, nullptr);
  ASSERT_TRUE(trial.ok) << trial.message;
  EXPECT_NEAR((trial.cost - here.cost) / gamma, d.descent, 2e-2 * std::abs(d.descent));
}

TEST(Puppet, TheEntranceStartsAtRestAndJoinsTheSourceSmoothly) {
  const Model puppet(loadModelDescription(modelFilePath("puppet")));
  const MorphConfig config = loadMorphConfig("puppet");
  ASSERT_GT(config.lead_in, 0.0);
  SourceMotion motion = readSourceMotion(testing::packagePath("data/mocap/cmu-01_01.bvh"), defaultConfigPath("puppet"),
                                         {0.0, 2.0});
  const Matrix mapped = mapConfigurations(puppet, config.map, motion);
  Matrix entered = mapped;
  enterFromRest(puppet, motion.times, config.lead_in, entered);
  const Vector rest = puppet.restState().head(puppet.numConfiguration());
  EXPECT_LT((entered.row(0).transpose() - rest).cwiseAbs().maxCoeff(), 1e-12);
  const int nd = puppet.numDynamic();
  for (size_t k = 1; k < motion.times.size(); ++k) {
    const double t = motion.times[k] - motion.times.front();
    if (t >= config.lead_in) {
      EXPECT_EQ(entered.row(k), mapped.row(k)) << "t = " << t;
    } else {
      const double s = t / config.lead_in, w = s * s * (3 - 2 * s);
      EXPECT_LT((entered.row(k).head(nd) - (rest.head(nd).transpose() + w * (mapped.row(k).head(nd) - rest.head(nd).transpose())))
                    .cwiseAbs()
                    .maxCoeff(),
                1e-12);
    }
  }
  // From rest with zero rate: the first step is second order in the sample time.
  const double dt = motion.times[1] - motion.times[0];
  EXPECT_LT((entered.row(1) - entered.row(0)).head(nd).cwiseAbs().maxCoeff(),
            10.0 * dt * dt / (config.lead_in * config.lead_in) * (mapped.row(1) - rest.transpose()).head(nd).cwiseAbs().maxCoeff() + 1e-12);
}

TEST(Puppet, TheChainGuardActsOnlyNearTheSingularSetWithExactDerivatives) {
  const Model puppet(loadModelDescription(modelFilePath("puppet")));
  const auto guard = makeSingularityGuard(puppet, "guard", {"lshoulder_ry"}, 15.0 * M_PI / 180.0, 2.0);
  CostModel model;
  model.terms = {guard};
  PuppetWindow w("cmu-01_01.bvh", 1.0, 0.2);
  Cost cost(puppet, std::make_shared<CostModel>(model), *w.problem.desired, w.problem.end_time);
  const int j = puppet.configurationIndex("lshoulder_ry");
  Vector x = puppet.restState(), u = Vector::Zero(puppet.numInput());
  for (const double b : {0.0, 1.0, 1.2}) {  // farther than 15 degrees from 90: no cost
    x[j] = b;
    EXPECT_EQ(cost.running(1.1, x, u), 0.0) << b;
  }
  for (const double b : {1.35, 1.5, 1.57, 1.6, -1.45}) {
    x[j] = b;
    EXPECT_GT(cost.running(1.1, x, u), 0.0) << b;
    CostDerivatives d;
    cost.runningDerivatives(1.1, x, u, Hessian::kFull, d);
    const double h = 1e-6;
    Vector xp = x, xm = x;
    xp[j] += h;
    xm[j] -= h;
    EXPECT_NEAR(d.lx[j], (cost.running(1.1, xp, u) - cost.running(1.1, xm, u)) / (2 * h), 1e-6 * (1 + std::abs(d.lx[j])));
    Vector ap, bp, am, bm;
    cost.runningGradient(1.1, xp, u, ap, bp);
    cost.runningGradient(1.1, xm, u, am, bm);
    EXPECT_NEAR(d.lxx(j, j), (ap[j] - am[j]) / (2 * h), 1e-5 * (1 + std::abs(d.lxx(j, j)))) << b;
  }
  // At the singular set itself it costs its weight.
  x[j] = M_PI / 2;
  EXPECT_NEAR(cost.running(1.1, x, u), 2.0, 1e-12);
}

}  // namespace
}  // namespace marionette_morph
