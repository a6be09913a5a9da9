// The cost terms and their derivatives against central finite differences (the
// oracle): body-fixed points and directions and their Jacobians and Hessians; each
// term's gradient, Gauss-Newton and full Hessian; the sum and its terminal part.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <fstream>
#include <functional>
#include <random>

#include "marionette_morph/core/kinematics.hpp"
#include "marionette_morph/io/model_file.hpp"
#include "marionette_morph/io/morph_job.hpp"
#include "marionette_morph/pronto/constraints.hpp"
#include "marionette_morph/pronto/cost.hpp"
#include "test_helpers.hpp"

namespace marionette_morph {
namespace {

Model puppet() { return Model(loadModelDescription(modelFilePath("puppet"))); }

/// A configuration about the rest pose with every joint turned by up to 0.8 rad.
Vector randomConfiguration(const Model& model, std::mt19937& rng) {
  std::uniform_real_distribution<double> d(-1.0, 1.0);
  Vector q = model.restState().head(model.numConfiguration());
  for (int i = 0; i < model.numDynamic(); ++i) q[i] += 0.8 * d(rng);
  return q;
}

TEST(Kinematics, PointAndDirectionDerivativesMatchFiniteDifferences) {
  // Every body of the puppet (its chains mix prismatic and revolute joints), a point
  // and a direction on each, at random configurations.
  const Model m = puppet();
  const int nq = m.numConfiguration();
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> d(-1.0, 1.0);
  const double h = 1e-6;
  double worst_jacobian = 0.0, worst_hessian = 0.0;
  for (int trial = 0; trial < 5; ++trial) {
    const Vector q = randomConfiguration(m, rng);
    BodyFrames frames, plus, minus;
    computeBodyFrames(m, q, frames);
    for (int body = 0; body < m.numBodies(); ++body) {
      const std::vector<int> chain = jointChain(m, body);
      if (chain.empty()) continue;
      const Vector3 offset(0.3 * d(rng), 0.3 * d(rng), 0.3 * d(rng)), lambda(d(rng), d(rng), d(rng));
      for (const Attachment kind : {Attachment::kPoint, Attachment::kDirection}) {
        const Vector3 v = attachedVector(frames, body, offset, kind);
        Matrix jacobian(3, nq), hessian = Matrix::Zero(nq, nq);
        attachedJacobian(m, frames, chain, v, kind, jacobian);
        addAttachedHessian(m, frames, chain, v, kind, lambda, 1.0, hessian);
        EXPECT_LT((hessian - hessian.transpose()).cwiseAbs().maxCoeff(), 1e-15);
        for (int i = 0; i < nq; ++i) {
          Vector qp = q, qm = q;
          qp[i] += h;
          qm[i] -= h;
          computeBodyFrames(m, qp, plus);
          computeBodyFrames(m, qm, minus);
          const Vector3 vp = attachedVector(plus, body, offset, kind), vm = attachedVector(minus, body, offset, kind);
          worst_jacobian = std::max(worst_jacobian, (jacobian.col(i) - (vp - vm) / (2 * h)).cwiseAbs().maxCoeff());
          // Column i of the contracted Hessian: d/dq_i (J' lambda).
          Matrix jp(3, nq), jm(3, nq);
          attachedJacobian(m, plus, chain, vp, kind, jp);
          attachedJacobian(m, minus, chain, vm, kind, jm);
          const Vector fd = (jp - jm).transpose() * lambda / (2 * h);
          worst_hessian = std::max(worst_hessian, (hessian.col(i) - fd).cwiseAbs().maxCoeff());
        }
      }
    }
  }
  EXPECT_LT(worst_jacobian, 1e-8);
  EXPECT_LT(worst_hessian, 1e-7);
  std::printf("largest difference from finite differences: Jacobian %.2e, Hessian %.2e\n", worst_jacobian, worst_hessian);
}

/// The puppet's config with body terms, and a problem on a short CMU window.
struct PuppetCost {
  MorphConfig config = loadMorphConfig("puppet");
  MorphProblem problem = buildMorphProblem(
      config, readSourceMotion(testing::packagePath("data/mocap/cmu-05_12.bvh"), defaultConfigPath("puppet"), {2.0, 0.5}));
};

/// A state and input near the desired trajectory at t (random joint offsets and rates).
void randomPoint(const MorphProblem& p, std::mt19937& rng, double t, Vector& x, Vector& u) {
  std::uniform_real_distribution<double> d(-1.0, 1.0);
  const int nx = p.model->numState(), nu = p.model->numInput();
  x.resize(nx);
  u.resize(nu);
  p.desired->evaluate(t, x, u);
  for (int i = 0; i < nx; ++i) x[i] += 0.3 * d(rng);
  for (int i = 0; i < nu; ++i) u[i] += d(rng);
}

TEST(CostTerms, GradientsAndHessiansOfEveryTermMatchFiniteDifferences) {
  PuppetCost pc;
  const MorphProblem& p = pc.problem;
  ASSERT_GE(p.cost->terms.size(), 3u) << "the puppet's config has body terms";
  const int nx = p.model->numState(), nu = p.model->numInput();
  std::mt19937 rng(9);
  const double h = 1e-6;
  // With the constraints' barrier on taut strings and rig limits on two control points:
  // at these random points some tensions are negative (its quadratic part), some above
  // delta (the log).
  auto constraints = std::make_shared<ConstraintSet>(modelConstraints(*p.model, true));
  constraints->bounds.push_back({p.model->configurationIndex("left_arm_string_x"), -0.3, 0.4});
  constraints->bounds.push_back({p.model->configurationIndex("right_arm_string_length"), 0.2, INFINITY});
  std::vector<std::shared_ptr<const CostTerm>> terms = p.cost->terms;
  terms.push_back(makeConstraintBarrier(*p.model, constraints, 0.5, 0.05));
  // Both orientation metrics, whichever the config uses.
  for (const OrientationMetric metric : {OrientationMetric::kChordal, OrientationMetric::kGeodesic})
    terms.push_back(makeBodyOrientation(*p.model, metric == OrientationMetric::kChordal ? "chordal" : "geodesic",
                                        {{"pelvis", 2.0}, {"left_radius", 1.0}, {"right_tibia", 0.5}}, 1.0, 1.0, metric));
  for (const auto& term : terms) {
    CostModel single;
    single.terms.push_back(term);
    Cost cost(*p.model, std::make_shared<CostModel>(single), *p.desired, p.end_time);
    for (int trial = 0; trial < 3; ++trial) {
      const double t = p.start_time + 0.1 + 0.1 * trial;
      Vector x, u;
      randomPoint(p, rng, t, x, u);
      CostDerivatives gauss_newton, full;
      cost.runningDerivatives(t, x, u, Hessian::kGaussNewton, gauss_newton);
      cost.runningDerivatives(t, x, u, Hessian::kFull, full);
      if (term->dependsOnTensions()) {
        // Its full Hessian: the Gauss-Newton one here plus the tensions' curvature
        // weighted by its gradient in them, which the Newton terms carry.
        Vector c;
        cost.tensionGradient(t, x, u, c);
        ModelData data(*p.model);
        computeDynamicsSecondDerivatives(*p.model, data, x, u, Vector::Zero(nx), &c);
        full.lxx += data.hess_xx;
        full.lxu += data.hess_xu;
      }
      // Gradient against differences of the value, full Hessian against differences
      // of the gradient, in every state and input direction.
      Vector z(nx + nu);
      z << x, u;
      double scale = std::max(1.0, std::abs(cost.running(t, x, u)));
      for (int i = 0; i < nx + nu; ++i) {
        Vector zp = z, zm = z;
        zp[i] += h;
        zm[i] -= h;
        const Vector xp = zp.head(nx), up = zp.tail(nu), xm = zm.head(nx), um = zm.tail(nu);
        const double fd = (cost.running(t, xp, up) - cost.running(t, xm, um)) / (2 * h);
        const double exact = i < nx ? full.lx[i] : full.lu[i - nx];
        EXPECT_NEAR(exact, fd, 1e-6 * scale) << term->name() << " gradient " << i;
        Vector ap, bp, am, bm;
        cost.runningGradient(t, xp, up, ap, bp);
        cost.runningGradient(t, xm, um, am, bm);
        Vector column(nx + nu), exact_column(nx + nu);
        column << (ap - am) / (2 * h), (bp - bm) / (2 * h);
        if (i < nx) exact_column << full.lxx.col(i), full.lxu.transpose().col(i);
        else exact_column << full.lxu.col(i - nx), full.luu.col(i - nx);
        // (The tensions' curvature comes from forward differences of their exact
        // gradient, as the Newton terms' do: 1e-5 relative, as those are checked.)
        const double relative = term->dependsOnTensions() ? 1e-5 : 1e-6;
        EXPECT_LT((exact_column - column).cwiseAbs().maxCoeff(),
                  relative * std::max(scale, exact_column.cwiseAbs().maxCoeff()))
            << term->name() << " Hessian column " << i;
      }
      // Gauss-Newton: symmetric, positive semidefinite, equal to the full Hessian
      // where the residual is zero (the desired state itself).
      EXPECT_LT((gauss_newton.lxx - gauss_newton.lxx.transpose()).cwiseAbs().maxCoeff(),
                1e-15 * std::max(1.0, gauss_newton.lxx.cwiseAbs().maxCoeff()));
      EXPECT_GT(Eigen::SelfAdjointEigenSolver<Matrix>(gauss_newton.lxx).eigenvalues().minCoeff(), -1e-9);
      Vector xd(nx), ud(nu);
      p.desired->evaluate(t, xd, ud);
      CostDerivatives at_gn, at_full;
      cost.runningDerivatives(t, xd, ud, Hessian::kGaussNewton, at_gn);
      cost.runningDerivatives(t, xd, ud, Hessian::kFull, at_full);
      if (term->dependsOnTensions()) continue;  // its reference is zero tension, not the desired trajectory
      EXPECT_LT((at_gn.lxx - at_full.lxx).cwiseAbs().maxCoeff(), 1e-12) << term->name();
      EXPECT_LT(at_gn.lx.cwiseAbs().maxCoeff(), 1e-12) << term->name() << ": zero gradient on the desired trajectory";
      EXPECT_NEAR(cost.running(t, xd, ud), 0.0, 1e-20);
    }
  }
}

TEST(CostTerms, TheGeodesicOrientationIsTheSquaredAngleWithExactDerivativesUpToNearlyAHalfTurn) {
  PuppetCost pc;
  const MorphProblem& p = pc.problem;
  const Model& m = *p.model;
  const int nx = m.numState(), nu = m.numInput(), nq = m.numConfiguration();
  const std::vector<std::string> names = {"pelvis", "left_radius", "right_tibia"};
  std::vector<TrackedBody> bodies;
  for (const std::string& b : names) bodies.push_back({b, 1.0});
  CostModel single;
  single.terms.push_back(makeBodyOrientation(m, "geodesic", bodies, 1.0, 1.0, OrientationMetric::kGeodesic));
  Cost cost(m, std::make_shared<CostModel>(single), *p.desired, p.end_time);
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> d(-2.5, 2.5);
  const double h = 1e-6;
  int far_points = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const double t = p.start_time + 0.01 * trial;
    Vector x(nx), u(nu);
    p.desired->evaluate(t, x, u);
    Vector xd = x;
    for (int i = 0; i < m.numDynamic(); ++i) x[i] += d(rng);
    // The angles, from the trace, independently of the term's own log map.
    BodyFrames at, desired;
    computeBodyFrames(m, x.head(nq), at);
    computeBodyFrames(m, xd.head(nq), desired);
    double expected = 0.0, largest = 0.0;
    for (const std::string& b : names) {
      const int i = m.bodyIndex(b);
      const double cosine = std::clamp((at.rotation[i] * desired.rotation[i].transpose()).trace() * 0.5 - 0.5, -1.0, 1.0);
      const double theta = std::acos(cosine);
      expected += theta * theta;
      largest = std::max(largest, theta);
    }
    EXPECT_NEAR(cost.running(t, x, u), expected, 1e-9 * std::max(1.0, expected));
    if (largest > M_PI - 0.05) continue;  // the log map turns its axis over at a half turn
    if (largest > 2.5) ++far_points;
    CostDerivatives full;
    cost.runningDerivatives(t, x, u, Hessian::kFull, full);
    for (int i = 0; i < nq; ++i) {
      Vector xp = x, xm = x;
      xp[i] += h;
      xm[i] -= h;
      EXPECT_NEAR(full.lx[i], (cost.running(t, xp, u) - cost.running(t, xm, u)) / (2 * h), 1e-6 * std::max(1.0, expected))
          << "gradient " << i << " at trial " << trial;
      Vector ap, bp, am, bm;
      cost.runningGradient(t, xp, u, ap, bp);
      cost.runningGradient(t, xm, u, am, bm);
      EXPECT_LT((full.lxx.col(i) - (ap - am) / (2 * h)).cwiseAbs().maxCoeff(), 1e-6 * std::max(1.0, expected))
          << "Hessian column " << i << " at trial " << trial;
    }
  }
  EXPECT_GE(far_points, 3) << "some points with an error past 2.5 rad (143 degrees)";
}

TEST(CostTerms, TheSumIsItsWeightedTermsAndTheTerminalCostTheirTerminalWeights) {
  PuppetCost pc;
  const MorphProblem& p = pc.problem;
  Cost cost = p.makeCost();
  EXPECT_FALSE(cost.constantHessian());  // body terms: their Hessians vary with q
  std::mt19937 rng(2);
  Vector x, u;
  randomPoint(p, rng, p.start_time + 0.25, x, u);
  Vector values(cost.numTerms()), terminal(cost.numTerms());
  cost.runningTerms(p.start_time + 0.25, x, u, values);
  EXPECT_NEAR(values.sum(), cost.running(p.start_time + 0.25, x, u), 1e-12 * values.sum());
  cost.terminalTerms(x, terminal);
  EXPECT_NEAR(terminal.sum(), cost.terminal(x), 1e-12 * terminal.sum());
  for (int k = 0; k < cost.numTerms(); ++k) {
    const CostTerm& term = *p.cost->terms[k];
    // Off the desired trajectory every tracking term costs something; the chain guard
    // only near its singular set.
    if (term.name() == "chain_guard") {  // (the effort, string_effort, is never zero: the strings carry the puppet)
      EXPECT_GE(values[k], 0.0);
    } else {
      EXPECT_GT(values[k], 0.0) << term.name();
    }
    if (term.dependsOnInput()) {
      EXPECT_EQ(terminal[k], 0.0) << term.name();
    }
  }
  // The terminal gradient against differences of the terminal cost.
  const Vector g = cost.terminalGradient(x);
  for (int i = 0; i < x.size(); ++i) {
    Vector xp = x, xm = x;
    xp[i] += 1e-6;
    xm[i] -= 1e-6;
    EXPECT_NEAR(g[i], (cost.terminal(xp) - cost.terminal(xm)) / 2e-6, 1e-6 * std::max(1.0, cost.terminal(x))) << i;
  }
}

TEST(CostTerms, TheArmsTrackingCostHasConstantDiagonalHessians) {
  testing::WavingMorph w;
  Cost cost = w.problem.makeCost();
  ASSERT_TRUE(cost.constantHessian());
  EXPECT_EQ(cost.stateHessianDiagonal(), 2.0 * w.config.weights.state);
  EXPECT_EQ(cost.inputHessianDiagonal(), 2.0 * w.config.weights.input);
  EXPECT_EQ(cost.terminalHessianDiagonal(), 2.0 * w.config.weights.terminal);
  // And its value is the paper's (x - xd)' Q (x - xd) + (u - ud)' R (u - ud).
  Vector x = w.problem.initial_state, u = Vector::Constant(2, 0.3), xd(8), ud(2);
  w.problem.desired->evaluate(1.0, xd, ud);
  EXPECT_NEAR(cost.running(1.0, x, u),
              (x - xd).cwiseAbs2().dot(w.config.weights.state) + (u - ud).cwiseAbs2().dot(w.config.weights.input), 1e-12);
}

TEST(CostTerms, BadTermsAreNamed) {
  const Model m = puppet();
  auto message = [](const std::function<void()>& f) {
    try {
      f();
    } catch (const MorphError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(message([&] { makeBodyOrientation(m, "limbs", {{"left_wing", 1.0}}); }).find("no body 'left_wing'"),
            std::string::npos);
  EXPECT_NE(message([&] { makeBodyPosition(m, "points", {{"hand", "pelvis", Vector3::Zero(), -1.0}}); }).find("point 'hand'"),
            std::string::npos);
  CostModel twice;
  twice.terms = {makeInputTracking("a", Vector::Ones(18)), makeInputTracking("a", Vector::Ones(18))};
  EXPECT_NE(message([&] { twice.validate(); }).find("'a' is used twice"), std::string::npos);
  // From YAML: the file's key is named.
  const std::string path = ::testing::TempDir() + "bad_terms.yaml";
  std::string text;
  {
    std::ifstream in(defaultConfigPath("puppet"));
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  std::ofstream(path) << text << "\n";
  const size_t at = text.find("left_humerus:");
  ASSERT_NE(at, std::string::npos);
  std::ofstream(path) << text.substr(0, at) + "left_hmerus:" + text.substr(at + 13);
  const std::string e = message([&] { loadMorphConfig("puppet", path); });
  EXPECT_NE(e.find("cost_terms"), std::string::npos) << e;
  EXPECT_NE(e.find("left_hmerus"), std::string::npos) << e;
  // An orientation metric that is neither: the term and its key named.
  const size_t type_at = text.find("type: body_orientation");
  ASSERT_NE(type_at, std::string::npos);
  const size_t line_end = text.find('\n', type_at);
  std::ofstream(path) << text.substr(0, line_end) + "\n    metric: angular" + text.substr(line_end);
  const std::string bad_metric = message([&] { loadMorphConfig("puppet", path); });
  EXPECT_NE(bad_metric.find("limb_orientation.metric: 'angular' is not chordal or geodesic"), std::string::npos)
      << bad_metric;
}

}  // namespace
}  // namespace marionette_morph
