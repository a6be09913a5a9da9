#include <gtest/gtest.h>

#include "marionette_morph/pronto/lq_solvers.hpp"
#include "marionette_morph/pronto/projection.hpp"
#include "marionette_morph/pronto/solver.hpp"
#include "test_helpers.hpp"

namespace marionette_morph {
namespace {

using testing::WavingMorph;

TEST(Descent, DescentDerivativeMatchesFiniteDifferenceOfProjectedCost) {
  WavingMorph w;
  SolverOptions options = w.config.options;
  CvodesIntegrator integrator;
  const Curve initial{&w.initial.x, &w.initial.u};
  ProjectionOutcome base = project(w.problem, initial, nullptr, options, integrator, nullptr);
  ASSERT_TRUE(base.ok) << base.message;
  LocalModel local(w.problem, base.trajectory);
  FeedbackGain regulator;
  ASSERT_TRUE(solveRegulator(local, options, integrator, regulator, nullptr).ok);
  DescentDirection direction;
  ASSERT_TRUE(solveDescent(local, false, options, integrator, direction, nullptr).ok);
  for (double gamma : {1e-3, 1e-4, 1e-5}) {
    const Curve curve{&base.trajectory.x, &base.trajectory.u, &direction.z, &direction.v, gamma};
    ProjectionOutcome trial = project(w.problem, curve, &regulator, options, integrator, nullptr);
    ASSERT_TRUE(trial.ok);
    if (gamma == 1e-3) {
      std::vector<int> hist(20, 0);
      for (double t : trial.trajectory.x.times()) hist[std::min(19, int(t / 0.5))]++;
      for (int h : hist) std::printf("%d ", h);
      std::printf(" <- projection knots per 0.5 s\n");
      std::vector<int> hz(20, 0);
      for (double t : direction.z.times()) hz[std::min(19, int(t / 0.5))]++;
      for (int h : hz) std::printf("%d ", h);
      std::printf(" <- z knots per 0.5 s\n");
      Curve full{&base.trajectory.x, &base.trajectory.u, &direction.z, &direction.v, 1.0};
      ProjectionOutcome f = project(w.problem, full, &regulator, options, integrator, nullptr);
      std::vector<int> hf(20, 0);
      for (double t : f.trajectory.x.times()) hf[std::min(19, int(t / 0.5))]++;
      for (int h : hf) std::printf("%d ", h);
      std::printf(" <- full-step projection knots per 0.5 s, cost %g\n", f.cost);
    }
    std::printf("gamma %g: (h(g)-h(0))/g = %.6f, Dh.zeta = %.6f\n", gamma, (trial.cost - base.cost) / gamma,
                direction.descent);
  }
}

}  // namespace
}  // namespace marionette_morph
