// The mechanical model: rest equilibrium, tensions, and every derivative against
// central finite differences (the oracle) at random states.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <fstream>
#include <random>

#include "marionette_morph/core/model.hpp"
#include "marionette_morph/core/small_lu.hpp"
#include "marionette_morph/core/paper_arm.hpp"
#include "marionette_morph/core/statics.hpp"
#include "marionette_morph/io/model_file.hpp"
#include "marionette_morph/mapping/source_map.hpp"
#include "../src/core/dual.hpp"      // dual numbers in every direction, as the oracle
#include "../src/core/residual.hpp"  // the Newton-Euler residual, as the oracle

namespace marionette_morph {
namespace {

Model arm() { return Model(paperArmDescription()); }

/// A random state about the rest pose: random joints, strings near above their hooks
/// (so the loops can close), random velocities; optionally moved onto the manifold.
Vector randomState(const Model& model, std::mt19937& rng, bool on_manifold) {
  std::uniform_real_distribution<double> d(-1.0, 1.0);
  const int nq = model.numConfiguration();
  Vector x = model.restState();
  for (int i = 0; i < model.numDynamic(); ++i) x[i] += 0.4 * d(rng);
  Vector q = x.head(nq);
  placeStringsAboveHooks(model, q);
  x.head(nq) = q;
  // Shorter strings and shifted control points: loops that the joints can close.
  for (int s = 0; s < model.numStrings(); ++s) {
    x[model.stringLengthIndex(s)] -= 0.02 * std::abs(d(rng));
    for (int a : model.stringAnchorIndex(s))
      if (a >= 0) x[a] += 0.02 * d(rng);
  }
  for (int i = nq; i < x.size(); ++i) x[i] = d(rng);
  if (on_manifold) {
    EXPECT_TRUE(projectOntoConstraints(model, x));
  }
  return x;
}

Vector randomVector(int n, std::mt19937& rng, double scale) {
  std::uniform_real_distribution<double> d(-scale, scale);
  Vector v(n);
  for (int i = 0; i < n; ++i) v[i] = d(rng);
  return v;
}

TEST(PaperArm, NamesAndDimensionsFollowTheSpec) {
  const Model m = arm();
  EXPECT_EQ(m.numState(), 8);
  EXPECT_EQ(m.numInput(), 2);
  EXPECT_EQ(m.configurationNames(), (std::vector<std::string>{"shoulder", "elbow", "string_x", "string_length"}));
  EXPECT_EQ(m.inputNames(), (std::vector<std::string>{"string_x_ddot", "string_length_ddot"}));
  const Vector rest = m.restState();
  EXPECT_NEAR(rest[2], 0.0719138, 1e-7);
  EXPECT_NEAR(rest[3], 0.7316374, 1e-7);
}

TEST(PaperArm, RestPoseIsAnEquilibriumWithTheSpecTension) {
  const Model m = arm();
  ModelData data(m);
  computeDynamics(m, data, m.restState(), Vector::Zero(2));
  EXPECT_LT(data.xdot.lpNorm<Eigen::Infinity>(), 1e-12);
  EXPECT_NEAR(data.tension[0], 0.04 * 9.81 / 2.0, 1e-12);  // m2 g / 2, pulling
  EXPECT_LT(constraintResidual(m, m.restState().head(4)).norm(), 1e-15);
}

TEST(PaperArm, SwingingModeAboutRestIsStableNearOnePointTwoHertz) {
  const Model m = arm();
  ModelData data(m);
  computeDynamicsDerivatives(m, data, m.restState(), Vector::Zero(2));
  // With the string variables held (u = 0, their rows removed), the joints' motion.
  const Eigen::VectorXcd eig = data.A.eigenvalues();
  double best = 0.0;
  for (int i = 0; i < eig.size(); ++i) {
    EXPECT_LT(eig[i].real(), 1e-9);
    best = std::max(best, std::abs(eig[i].imag()) / (2 * M_PI));
  }
  EXPECT_NEAR(best, 1.2, 0.15);
}

TEST(PaperArm, StraightArmUnderVerticalStringIsReportedSingular) {
  const Model m = arm();
  ModelData data(m);
  Vector x = Vector::Zero(8);
  x << 0.0, 0.0, 0.0, 0.75, 0, 0, 0, 0;
  EXPECT_THROW(computeDynamics(m, data, x, Vector::Zero(2)), MorphError);
}

TEST(Derivatives, JacobiansMatchFiniteDifferences) {
  const Model m = arm();
  ModelData data(m);
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const Vector x = randomState(m, rng, trial % 2 == 0);
    const Vector u = randomVector(2, rng, 2.0);
    computeDynamicsDerivatives(m, data, x, u);
    Matrix a_fd, b_fd;
    finiteDifferenceDerivatives(m, x, u, a_fd, b_fd);
    const double scale = 1.0 + a_fd.cwiseAbs().maxCoeff();
    EXPECT_LT((data.A - a_fd).cwiseAbs().maxCoeff(), 1e-6 * scale) << "trial " << trial;
    EXPECT_LT((data.B - b_fd).cwiseAbs().maxCoeff(), 1e-6 * scale) << "trial " << trial;
    // and f itself is unchanged by the derivative pass
    const Vector f = data.xdot;
    computeDynamics(m, data, x, u);
    EXPECT_LT((f - data.xdot).norm(), 1e-12);
  }
}

/// dr/d(q, qdot) of the residual by dual numbers seeded in every direction, 8 at a time.
Matrix allDualResidualJacobian(const Model& model, const Vector& q, const Vector& qd, const Vector& qdd,
                               const Vector& lambda) {
  using Dual = detail::Dual<8>;
  using DualVector = Eigen::Matrix<Dual, Eigen::Dynamic, 1>;
  auto lift = [](const Vector& v) {
    DualVector d(v.size());
    for (int i = 0; i < v.size(); ++i) d[i] = Dual(v[i]);
    return d;
  };
  DualVector q_ad = lift(q), qd_ad = lift(qd), qdd_ad = lift(qdd), lambda_ad = lift(lambda), r;
  const int nq = static_cast<int>(q.size());
  Matrix jac(model.numDynamic() + model.numStrings(), 2 * nq);
  auto seed = [&](int j) -> Dual& { return j < nq ? q_ad[j] : qd_ad[j - nq]; };
  for (int first = 0; first < 2 * nq; first += 8) {
    const int count = std::min(8, 2 * nq - first);
    for (int c = 0; c < count; ++c) seed(first + c).d[c] = 1.0;
    detail::inverseDynamicsResidual<Dual>(model, q_ad, qd_ad, qdd_ad, lambda_ad, r);
    for (int row = 0; row < jac.rows(); ++row)
      for (int c = 0; c < count; ++c) jac(row, first + c) = r[row].d[c];
    for (int c = 0; c < count; ++c) seed(first + c).d[c] = 0.0;
  }
  return jac;
}

TEST(Derivatives, TheKinematicVariablesClosedFormColumnsAreTheDualNumbersOwn) {
  // computeDynamicsDerivatives seeds dual numbers in the dynamic variables only and writes
  // the kinematic variables' residual columns in closed form (through the strings'
  // anchors and lengths): the same Jacobian as dual numbers in every direction, to
  // round-off (measured 2e-16 relative), on the arm and the puppet.
  const Model paper_arm = arm(), puppet(loadModelDescription(modelFilePath("puppet")));
  for (const Model* model : {&paper_arm, &puppet}) {
    ModelData data(*model);
    std::mt19937 rng(5);
    const int nq = model->numConfiguration(), nd = model->numDynamic();
    double worst = 0.0;
    for (int trial = 0; trial < 10; ++trial) {
      const Vector x = randomState(*model, rng, true);
      const Vector u = randomVector(model->numInput(), rng, 2.0);
      computeDynamicsDerivatives(*model, data, x, u);
      Vector qdd(nq);
      qdd << data.acc_mult.head(nd), u;
      const Matrix oracle = allDualResidualJacobian(*model, x.head(nq), x.tail(nq), qdd, data.multipliers);
      const Matrix state_columns = data.residual_jacobian.leftCols(2 * nq);
      worst = std::max(worst, (state_columns - oracle).cwiseAbs().maxCoeff() / (1.0 + oracle.cwiseAbs().maxCoeff()));
    }
    EXPECT_LT(worst, 1e-13) << model->name();
  }
}

TEST(Derivatives, NewtonHessiansMatchSecondFiniteDifferences) {
  const Model m = arm();
  ModelData data(m), scratch(m);
  std::mt19937 rng(11);
  for (int trial = 0; trial < 10; ++trial) {
    const Vector x = randomState(m, rng, true);
    const Vector u = randomVector(2, rng, 2.0);
    const Vector p = randomVector(8, rng, 1.0);
    computeDynamicsSecondDerivatives(m, data, x, u, p);
    // Oracle: second central differences of the scalar p' f(x, u).
    auto pf = [&](const Vector& xx, const Vector& uu) {
      computeDynamics(m, scratch, xx, uu);
      return p.dot(scratch.xdot);
    };
    const int nx = 8, nu = 2;
    Matrix h(nx + nu, nx + nu);
    const double e = 1e-4;
    for (int i = 0; i < nx + nu; ++i)
      for (int j = 0; j < nx + nu; ++j) {
        auto shifted = [&](double si, double sj) {
          Vector xx = x, uu = u;
          (i < nx ? xx[i] : uu[i - nx]) += si;
          (j < nx ? xx[j] : uu[j - nx]) += sj;
          return pf(xx, uu);
        };
        h(i, j) = (shifted(e, e) - shifted(e, -e) - shifted(-e, e) + shifted(-e, -e)) / (4 * e * e);
      }
    const double scale = 1.0 + h.cwiseAbs().maxCoeff();
    EXPECT_LT((data.hess_xx - h.topLeftCorner(nx, nx)).cwiseAbs().maxCoeff(), 1e-4 * scale) << "trial " << trial;
    EXPECT_LT((data.hess_xu - h.topRightCorner(nx, nu)).cwiseAbs().maxCoeff(), 1e-4 * scale) << "trial " << trial;
    EXPECT_LT(h.bottomRightCorner(nu, nu).cwiseAbs().maxCoeff(), 1e-4 * scale);
  }
}

TEST(Constraints, JacobianMatchesFiniteDifferencesAndProjectionLandsOnTheManifold) {
  const Model m = arm();
  std::mt19937 rng(3);
  for (int trial = 0; trial < 10; ++trial) {
    Vector x = randomState(m, rng, false);
    const Vector q = x.head(4);
    const Matrix j = constraintJacobian(m, q);
    for (int c = 0; c < 4; ++c) {
      Vector qp = q, qm = q;
      qp[c] += 1e-6;
      qm[c] -= 1e-6;
      EXPECT_NEAR(j(0, c), (constraintResidual(m, qp)[0] - constraintResidual(m, qm)[0]) / 2e-6, 1e-7);
    }
    const Vector kinematic_before = x.segment(2, 2);
    ASSERT_TRUE(projectOntoConstraints(m, x));
    EXPECT_LT(constraintResidual(m, x.head(4)).cwiseAbs().maxCoeff(), 1e-13);
    EXPECT_LT(constraintVelocityResidual(m, x.head(4), x.tail(4)).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_EQ(x.segment(2, 2), kinematic_before);  // the string variables are driven, not corrected
  }
}

TEST(Constraints, PuppetJacobianMatchesFiniteDifferencesAndVelocities) {
  // The chain-rule Jacobian (one kinematics pass) on a tree with six strings: against
  // central differences of phi, and phi_dot = J qdot at random velocities.
  const Model puppet(loadModelDescription(modelFilePath("puppet")));
  const int nq = puppet.numConfiguration();
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  for (int trial = 0; trial < 5; ++trial) {
    Vector q = puppet.restState().head(nq), qd(nq);
    for (int i = 0; i < nq; ++i) {
      q[i] += 0.3 * unit(rng);
      qd[i] = unit(rng);
    }
    const Matrix j = constraintJacobian(puppet, q);
    for (int c = 0; c < nq; ++c) {
      Vector qp = q, qm = q;
      qp[c] += 1e-6;
      qm[c] -= 1e-6;
      const Vector fd = (constraintResidual(puppet, qp) - constraintResidual(puppet, qm)) / 2e-6;
      EXPECT_LT((j.col(c) - fd).cwiseAbs().maxCoeff(), 1e-7) << "trial " << trial << " column " << c;
    }
    EXPECT_LT((j * qd - constraintVelocityResidual(puppet, q, qd)).cwiseAbs().maxCoeff(), 1e-12) << "trial " << trial;
  }
}

TEST(Dynamics, PuppetAccelerationsAndTensionsSolveTheEquationsOfMotion) {
  // f comes from the KKT matrix [M_dd, -J_d'; J_d, 0] (mass matrix and constraint
  // Jacobian); the inverse-dynamics residual (Newton-Euler) at f's accelerations and
  // multipliers must vanish, at random states and inputs.
  const Model puppet(loadModelDescription(modelFilePath("puppet")));
  const int nq = puppet.numConfiguration(), nd = puppet.numDynamic();
  ModelData data(puppet);
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  for (int trial = 0; trial < 5; ++trial) {
    Vector x = puppet.restState(), u(puppet.numInput());
    for (int i = 0; i < x.size(); ++i) x[i] += (i < nq ? 0.3 : 1.0) * unit(rng);
    for (int i = 0; i < u.size(); ++i) u[i] = 2.0 * unit(rng);
    computeDynamics(puppet, data, x, u);
    Vector qdd(nq), r;
    qdd << data.xdot.segment(nq, nd), u;
    const Vector q = x.head(nq), qd = x.tail(nq), lambda = data.multipliers;
    detail::inverseDynamicsResidual<double>(puppet, q, qd, qdd, lambda, r);
    EXPECT_LT(r.cwiseAbs().maxCoeff(), 1e-9 * (1.0 + lambda.cwiseAbs().maxCoeff())) << "trial " << trial;
  }
}

TEST(ModelDescription, BadDescriptionsAreRejectedWithTheirName) {
  ModelDescription d = paperArmDescription();
  d.strings[0].body = "wrist";
  try {
    Model m(d);
    FAIL();
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("wrist"), std::string::npos);
  }
  d = paperArmDescription();
  d.kinematic_variables.push_back("elbow");
  EXPECT_THROW(Model m(d), MorphError);
}


TEST(Statics, GravityForcesAreTheGradientOfThePotential) {
  const Model model(paperArmDescription());
  Vector q = model.restState().head(model.numConfiguration());
  q[0] = 0.4;
  q[1] = 0.9;
  const Vector g = gravityForces(model, q);
  for (int j = 0; j < model.numDynamic(); ++j) {
    Vector qp = q, qm = q;
    qp[j] += 1e-6;
    qm[j] -= 1e-6;
    EXPECT_NEAR(g[j], (potentialEnergy(model, qp) - potentialEnergy(model, qm)) / 2e-6, 1e-7) << j;
  }
}

TEST(Statics, RestPoseIsTheSpecsAndAnEquilibriumFromAnotherStart) {
  const Model model(paperArmDescription());
  const Vector rest = model.restState().head(model.numConfiguration());
  const RestPoseResult same = findRestPose(model, rest);
  EXPECT_LT((same.configuration - rest).norm(), 1e-9);
  EXPECT_GT(same.min_stiffness, 0.0);
  // From another pose (strings put above the hook there): a stable static equilibrium.
  Vector start = rest;
  start[0] = 0.3;
  start[1] = 1.2;
  placeStringsAboveHooks(model, start);
  const RestPoseResult found = findRestPose(model, start);
  ModelData data(model);
  Vector x = Vector::Zero(model.numState());
  x.head(model.numConfiguration()) = found.configuration;
  computeDynamics(model, data, x, Vector::Zero(model.numInput()));
  EXPECT_LT(data.xdot.lpNorm<Eigen::Infinity>(), 1e-8) << "not at rest: " << data.xdot.transpose();
  EXPECT_LT(constraintResidual(model, found.configuration).lpNorm<Eigen::Infinity>(), 1e-12);
  EXPECT_EQ(found.configuration.tail(2), start.tail(2));  // the string variables are held
  EXPECT_GT(data.tension[0], 0.0);
  EXPECT_GT(found.min_stiffness, 0.0);
}


TEST(ModelFile, TheArmFromUrdfAndYamlIsThePapersArm) {
  const Model coded(paperArmDescription());
  const Model data(loadModelDescription(modelFilePath("paper_arm")));
  ASSERT_EQ(data.configurationNames(), coded.configurationNames());
  ASSERT_EQ(data.inputNames(), coded.inputNames());
  EXPECT_LT((data.restState() - coded.restState()).norm(), 1e-9);
  ModelData dc(coded), dd(data);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> uniform(-0.3, 0.3);
  for (int trial = 0; trial < 5; ++trial) {
    Vector x = coded.restState();
    for (int i = 0; i < x.size(); ++i) x[i] += uniform(rng);
    projectOntoConstraints(coded, x);
    Vector u(2);
    u << uniform(rng), uniform(rng);
    computeDynamicsDerivatives(coded, dc, x, u);
    computeDynamicsDerivatives(data, dd, x, u);
    EXPECT_LT((dc.xdot - dd.xdot).lpNorm<Eigen::Infinity>(), 1e-11);
    EXPECT_LT((dc.A - dd.A).lpNorm<Eigen::Infinity>(), 1e-9);
    EXPECT_LT((dc.B - dd.B).lpNorm<Eigen::Infinity>(), 1e-11);
    EXPECT_LT((dc.tension - dd.tension).lpNorm<Eigen::Infinity>(), 1e-11);
  }
}

TEST(ModelFile, BadFilesNameTheirFault) {
  auto errorOf = [](const std::string& yaml) {
    const std::string path = "/tmp/marionette_morph_test.model.yaml";
    std::ofstream(path) << yaml;
    try {
      loadModelDescription(path);
    } catch (const MorphError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  const std::string urdf = std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/urdf/paper_arm.urdf";
  const std::string string_ok = "strings: [{name: s, hook: {link: hand}, anchor: [string_x, 0.45, 0], length: string_length}]\n";
  // urdf is relative to the YAML's folder (/tmp).
  const std::string rel = "name: t\nurdf: ../.." + urdf + "\nkinematic_variables: [string_x, string_length]\n";
  EXPECT_NE(errorOf("name: t\n").find("missing 'urdf'"), std::string::npos);
  EXPECT_NE(errorOf(rel + "world_link: nowhere\n" + string_ok).find("world_link 'nowhere' is not a link"), std::string::npos)
      << errorOf(rel + "world_link: nowhere\n" + string_ok);
  EXPECT_NE(errorOf(rel + "world_link: model_world\nstrings: [{name: s, hook: {link: wing}, anchor: [string_x, 0.45, 0], length: string_length}]\n").find("wing"),
            std::string::npos);
  EXPECT_NE(errorOf(rel + "world_link: model_world\n" + string_ok + "rest: {nominal: {knee: 1}}\n").find("rest.nominal: 'knee'"),
            std::string::npos);
  // A fuzzer input: a world link below every joint left no moving joint (and the rest
  // pose search then read an empty matrix).
  const std::string below = "name: t\nurdf: ../.." + urdf +
                            "\nworld_link: lower_arm\nkinematic_variables: [string_x, string_length]\n"
                            "strings: [{name: s, hook: {link: hand}, anchor: [string_x, 0.45, 0], length: string_length}]\n";
  EXPECT_NE(errorOf(below).find("no joint moves below world_link 'lower_arm'"), std::string::npos) << errorOf(below);
}


TEST(ModelFile, ThePuppetHasTheSpecsVariablesAndHangsInAStableEquilibrium) {
  const Model puppet(loadModelDescription(modelFilePath("puppet")));
  EXPECT_EQ(puppet.numDynamic(), 22);
  EXPECT_EQ(puppet.numKinematic(), 18);
  EXPECT_EQ(puppet.numState(), 80);
  EXPECT_EQ(puppet.numInput(), 18);
  EXPECT_EQ(puppet.numStrings(), 6);
  const std::vector<std::string> dynamic = {"torso_tx", "torso_ty", "torso_tz", "torso_rz", "torso_ry", "torso_rx",
                                            "lhip_rz", "lhip_ry", "lhip_rx", "rhip_rz", "rhip_ry", "rhip_rx",
                                            "lknee_rx", "rknee_rx", "lshoulder_rz", "lshoulder_ry", "lshoulder_rx",
                                            "rshoulder_rz", "rshoulder_ry", "rshoulder_rx", "lelbow_rx", "relbow_rx"};
  for (const std::string& name : dynamic) {
    const int i = puppet.configurationIndex(name);
    EXPECT_TRUE(i >= 0 && i < puppet.numDynamic()) << name;
  }
  for (const std::string& s : puppet.stringNames())
    for (const char* v : {"_x", "_y", "_length"}) EXPECT_GE(puppet.configurationIndex(s + v), puppet.numDynamic()) << s + v;
  double mass = 0.0;
  for (const BodyDescription& b : puppet.description().bodies) mass += b.mass;
  EXPECT_NEAR(mass, 10 + 0.75 + 2 * (1.5 + 1.5 + 0.5 + 0.5), 1e-12);
  // At rest: no motion, loops closed, every string pulls and together they carry the weight.
  ModelData data(puppet);
  computeDynamics(puppet, data, puppet.restState(), Vector::Zero(puppet.numInput()));
  EXPECT_LT(data.xdot.lpNorm<Eigen::Infinity>(), 1e-9);
  EXPECT_LT(constraintResidual(puppet, puppet.restState().head(40)).lpNorm<Eigen::Infinity>(), 1e-12);
  EXPECT_GT(data.tension.minCoeff(), 0.0) << data.tension.transpose();
  EXPECT_NEAR(data.tension.sum(), mass * 9.8, 1e-6);  // the strings are vertical there
  EXPECT_GT(findRestPose(puppet, puppet.restState().head(40)).min_stiffness, 0.0);
  // Its derivatives against finite differences, away from rest.
  Vector x = puppet.restState();
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> uniform(-0.1, 0.1);
  for (int i = 0; i < x.size(); ++i) x[i] += uniform(rng);
  ASSERT_TRUE(projectOntoConstraints(puppet, x));
  Vector u(puppet.numInput());
  for (int i = 0; i < u.size(); ++i) u[i] = uniform(rng);
  computeDynamicsDerivatives(puppet, data, x, u);
  Matrix A, B;
  finiteDifferenceDerivatives(puppet, x, u, A, B);
  EXPECT_LT((data.A - A).lpNorm<Eigen::Infinity>(), 1e-5 * std::max(1.0, A.lpNorm<Eigen::Infinity>()));
  EXPECT_LT((data.B - B).lpNorm<Eigen::Infinity>(), 1e-5 * std::max(1.0, B.lpNorm<Eigen::Infinity>()));
}

TEST(Derivatives, ThePuppetsTensionJacobianAndCurvatureMatchFiniteDifferences) {
  // The tensions' Jacobian is the multiplier rows of the implicit differentiation that
  // gives A and B; their curvature, weighted by c, the Hessians of c' tension taken with
  // the Newton terms' (a zero costate isolates it).
  const Model puppet(loadModelDescription(modelFilePath("puppet")));
  ModelData data(puppet), scratch(puppet);
  std::mt19937 rng(23);
  const int nx = puppet.numState(), nu = puppet.numInput(), ns = puppet.numStrings();
  for (int trial = 0; trial < 3; ++trial) {
    const Vector x = randomState(puppet, rng, true);
    const Vector u = randomVector(nu, rng, 2.0);
    const Vector c = randomVector(ns, rng, 1.0);
    computeDynamicsDerivatives(puppet, data, x, u);
    const Matrix jacobian = data.tension_jacobian;
    Matrix oracle(ns, nx + nu);
    for (int j = 0; j < nx + nu; ++j) {
      const double h = 1e-6;
      Vector xp = x, xm = x, up = u, um = u;
      (j < nx ? xp[j] : up[j - nx]) += h;
      (j < nx ? xm[j] : um[j - nx]) -= h;
      computeDynamics(puppet, scratch, xp, up);
      const Vector plus = scratch.tension;
      computeDynamics(puppet, scratch, xm, um);
      oracle.col(j) = (plus - scratch.tension) / (2 * h);
    }
    const double scale = 1.0 + oracle.cwiseAbs().maxCoeff();
    EXPECT_LT((jacobian - oracle).cwiseAbs().maxCoeff(), 1e-5 * scale) << "trial " << trial;
    // Curvature: differences of the exact gradient c' dT/d(x, u) in the state.
    computeDynamicsSecondDerivatives(puppet, data, x, u, Vector::Zero(nx), &c);
    Matrix hxx(nx, nx), hxu(nx, nu);
    for (int j = 0; j < nx; ++j) {
      const double h = 1e-6 * (1.0 + std::abs(x[j]));
      Vector xp = x, xm = x;
      xp[j] += h;
      xm[j] -= h;
      computeDynamicsDerivatives(puppet, scratch, xp, u);
      const Vector plus = scratch.tension_jacobian.transpose() * c;
      computeDynamicsDerivatives(puppet, scratch, xm, u);
      const Vector g = (plus - scratch.tension_jacobian.transpose() * c) / (2 * h);
      hxx.col(j) = g.head(nx);
      hxu.row(j) = g.tail(nu).transpose();
    }
    hxx = 0.5 * (hxx + hxx.transpose()).eval();
    const double hscale = 1.0 + hxx.cwiseAbs().maxCoeff();
    EXPECT_LT((data.hess_xx - hxx).cwiseAbs().maxCoeff(), 1e-5 * hscale) << "trial " << trial;
    EXPECT_LT((data.hess_xu - hxu).cwiseAbs().maxCoeff(), 1e-5 * hscale) << "trial " << trial;
    EXPECT_LT((data.tension_jacobian - jacobian).cwiseAbs().maxCoeff(), 1e-12 * scale) << "left at (x, u)";
  }
}

TEST(Derivatives, ThePuppetsNewtonHessiansAreTheFiniteDifferencesOfItsJacobians) {
  // The Hessians difference the gradient p' [A B] taken through one transposed KKT solve,
  // -(dr/dz)' K^-T (p, 0), not through A and B: on the puppet (six strings, a floating
  // torso) they must be the differences of p' [A B] from the Jacobians themselves.
  const Model puppet(loadModelDescription(modelFilePath("puppet")));
  ModelData data(puppet), scratch(puppet);
  std::mt19937 rng(17);
  const int nq = puppet.numConfiguration(), nd = puppet.numDynamic(), nx = puppet.numState(), nu = puppet.numInput();
  for (int trial = 0; trial < 3; ++trial) {
    const Vector x = randomState(puppet, rng, true);
    const Vector u = randomVector(nu, rng, 2.0);
    const Vector p = randomVector(nx, rng, 1.0);
    computeDynamicsSecondDerivatives(puppet, data, x, u, p);
    auto gradient = [&](const Vector& xx) {  // (A' p, B' p) over the dynamic rows
      computeDynamicsDerivatives(puppet, scratch, xx, u);
      Vector g(nx + nu);
      g << scratch.A.middleRows(nq, nd).transpose() * p.segment(nq, nd),
          scratch.B.middleRows(nq, nd).transpose() * p.segment(nq, nd);
      return g;
    };
    Matrix oracle_xx(nx, nx), oracle_xu(nx, nu);
    for (int j = 0; j < nx; ++j) {
      const double h = 1e-6 * (1.0 + std::abs(x[j]));
      Vector up = x, down = x;
      up[j] += h;
      down[j] -= h;
      const Vector dg = (gradient(up) - gradient(down)) / (2 * h);
      oracle_xx.col(j) = dg.head(nx);
      oracle_xu.row(j) = dg.tail(nu).transpose();
    }
    oracle_xx = 0.5 * (oracle_xx + oracle_xx.transpose()).eval();
    const double scale = 1.0 + oracle_xx.cwiseAbs().maxCoeff();
    EXPECT_LT((data.hess_xx - oracle_xx).cwiseAbs().maxCoeff(), 1e-5 * scale) << "trial " << trial;
    EXPECT_LT((data.hess_xu - oracle_xu).cwiseAbs().maxCoeff(), 1e-5 * scale) << "trial " << trial;
    // data is left at (x, u): its Jacobians are those of x.
    computeDynamicsDerivatives(puppet, scratch, x, u);
    EXPECT_LT((data.A - scratch.A).cwiseAbs().maxCoeff(), 1e-12 * (1.0 + scratch.A.cwiseAbs().maxCoeff()));
    EXPECT_LT((data.xdot - scratch.xdot).cwiseAbs().maxCoeff(), 1e-12 * (1.0 + scratch.xdot.cwiseAbs().maxCoeff()));
  }
}

TEST(SmallLu, SolvesPivotingSystemsAndRefusesAZeroPivot) {
  std::mt19937 rng(11);
  for (const int n : {1, 2, 3, 4, 5, 7, 8, 17, 36, 44, 45}) {  // the four-column blocks and their remainders
    auto randomMatrix = [&](int rows, int cols) {
      std::uniform_real_distribution<double> d(-1.0, 1.0);
      Matrix m(rows, cols);
      for (int i = 0; i < m.size(); ++i) m.data()[i] = d(rng);
      return m;
    };
    Matrix a = randomMatrix(n, n);
    if (n > 1) a(0, 0) = 0.0;  // the first column needs a row swap
    SmallLu lu;
    ASSERT_TRUE(lu.compute(a)) << n;
    Vector x = randomVector(n, rng, 2.0);
    const Vector b = a * x;
    Vector solved = b;
    lu.solveInPlace(solved);
    EXPECT_LT((solved - x).norm(), 1e-9 * (1.0 + x.norm())) << n;
    Vector transposed = a.transpose() * x;  // a' x = b', through the same factors
    lu.solveTransposeInPlace(transposed);
    EXPECT_LT((transposed - x).norm(), 1e-9 * (1.0 + x.norm())) << n;
    Matrix block = randomMatrix(n, 5), rhs = a * block;  // both block paths (n < 16 and n >= 16)
    lu.solveInPlace(rhs);
    EXPECT_LT((rhs - block).norm(), 1e-9 * (1.0 + block.norm())) << n;
  }
  Matrix singular = Matrix::Ones(3, 3);
  singular(2, 2) = 2.0;
  singular.row(1) = singular.row(0);
  EXPECT_FALSE(SmallLu().compute(Matrix::Zero(2, 2)));
  SmallLu lu;
  const bool ok = lu.compute(singular);
  EXPECT_TRUE(!ok || lu.matrixLU().diagonal().cwiseAbs().minCoeff() < 1e-12);
}

}  // namespace
}  // namespace marionette_morph
