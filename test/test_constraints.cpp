// Taut strings and rig limits: the relaxed log barrier against finite differences, the
// model and config keys, and the arm's constrained morphs (a motion that lowers the arm
// faster than it falls: pushing when bilateral, taut by default; the waving morph with
// its control point limited to the rig's reach).
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "marionette_morph/io/model_file.hpp"
#include "marionette_morph/pronto/constraints.hpp"
#include "command.hpp"
#include "test_helpers.hpp"

namespace marionette_morph {
namespace {
using testing::readFile;
using testing::runCommand;

TEST(RelaxedLogBarrier, DerivativesMatchFiniteDifferencesAndJoinTwiceDifferentiablyAtDelta) {
  const double delta = 0.05, h = 1e-7;
  for (const double c : {-2.0, -0.3, 0.0, 0.01, 0.049, 0.051, 0.2, 3.0}) {
    double d1 = 0.0, d2 = 0.0;
    const double value = relaxedLogBarrier(c, delta, &d1, &d2);
    EXPECT_TRUE(std::isfinite(value)) << c;
    double up1 = 0.0, down1 = 0.0;
    const double up = relaxedLogBarrier(c + h, delta, &up1), down = relaxedLogBarrier(c - h, delta, &down1);
    EXPECT_NEAR(d1, (up - down) / (2 * h), 1e-6 * std::max(1.0, std::abs(d1))) << c;
    EXPECT_NEAR(d2, (up1 - down1) / (2 * h), 1e-5 * std::max(1.0, std::abs(d2))) << c;
    EXPECT_GT(d2, 0.0) << "convex";
    EXPECT_LT(d1, 0.0) << "a larger margin always costs less";
  }
  // Above delta it is the log barrier itself; at delta both pieces agree to the second
  // derivative.
  EXPECT_DOUBLE_EQ(relaxedLogBarrier(0.7, delta), -std::log(0.7));
  double a1, a2, b1, b2;
  const double below = relaxedLogBarrier(delta * (1 - 1e-12), delta, &b1, &b2);
  const double above = relaxedLogBarrier(delta * (1 + 1e-12), delta, &a1, &a2);
  EXPECT_NEAR(below, above, 1e-9);
  EXPECT_NEAR(b1, a1, 1e-8 * std::abs(a1));
  EXPECT_NEAR(b2, a2, 1e-8 * a2);
}

TEST(Constraints, TheModelSaysEachStringsMinTensionAndTheRigsLimits) {
  const Model arm(loadModelDescription(modelFilePath("paper_arm")));
  ASSERT_EQ(arm.numStrings(), 1);
  EXPECT_DOUBLE_EQ(arm.description().strings[0].min_tension, 0.1) << "the default";
  const ConstraintSet taut = modelConstraints(arm, true), bilateral = modelConstraints(arm, false);
  EXPECT_EQ(taut.count(), 1);
  EXPECT_TRUE(bilateral.empty());
  EXPECT_NEAR(taut.tension_scale, 0.1 * 9.81, 1e-12) << "the arm's weight";
  EXPECT_EQ(taut.describe(arm, 0), "tension of 'string' >= 0.1 N");

  ModelDescription d = arm.description();
  d.rig_limits.push_back({"string_x", -0.5, 0.8});
  d.rig_limits.push_back({"string_length", 0.3, INFINITY});
  const Model limited(d);
  const ConstraintSet set = modelConstraints(limited, false);
  ASSERT_EQ(set.bounds.size(), 2u);
  EXPECT_EQ(set.count(), 3) << "two bounds on string_x, one on string_length";
  EXPECT_EQ(set.describe(limited, 1), "string_x <= 0.8 m");
  Vector x = limited.restState(), c;
  x[limited.configurationIndex("string_x")] = 0.9;
  set.margins(x, Vector(), c);
  EXPECT_NEAR(c[1], (0.8 - 0.9) / 1.3, 1e-12) << "outside by 0.1 m of a 1.3 m range";

  for (const RigLimit& bad : {RigLimit{"shoulder", -1.0, 1.0}, RigLimit{"string_x", 0.8, -0.5}, RigLimit{"nothing", 0, 1}}) {
    ModelDescription wrong = arm.description();
    wrong.rig_limits.push_back(bad);
    try {
      Model m(wrong);
      ADD_FAILURE() << bad.variable << " accepted";
    } catch (const MorphError& e) {
      EXPECT_NE(std::string(e.what()).find(bad.variable), std::string::npos) << e.what();
    }
  }
  ModelDescription slack = arm.description();
  slack.strings[0].min_tension = -1.0;
  EXPECT_THROW(Model m(slack), MorphError);
}

/// The arm's model file with `extra` appended, in a fresh folder beside its URDF.
std::string armModelFileWith(const std::string& extra, const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/constraints_" + name;
  runCommand("mkdir -p " + dir + "/config " + dir + "/urdf && cp " + testing::packagePath("urdf/paper_arm.urdf") + " " +
             dir + "/urdf/");
  std::ofstream(dir + "/config/paper_arm.model.yaml") << readFile(modelFilePath("paper_arm")) << extra;
  return dir + "/config/paper_arm.model.yaml";
}

TEST(Constraints, TheModelFileGivesMinTensionsAndRigLimitsAndNamesWhatIsWrong) {
  const ModelDescription d = loadModelDescription(armModelFileWith("rig_limits:\n  string_x: [null, 0.8]\n", "good"));
  EXPECT_DOUBLE_EQ(d.strings[0].min_tension, 0.1);
  ASSERT_EQ(d.rig_limits.size(), 1u);
  EXPECT_EQ(d.rig_limits[0].variable, "string_x");
  EXPECT_TRUE(std::isinf(d.rig_limits[0].lower));
  EXPECT_DOUBLE_EQ(d.rig_limits[0].upper, 0.8);
  {
    const std::string text = readFile(modelFilePath("paper_arm"));
    const std::string key = "    length: string_length\n";
    ASSERT_NE(text.find(key), std::string::npos);
    for (const auto& [value, expected] : std::vector<std::pair<std::string, std::string>>{{"0.3", ""}, {"-1", "min_tension"},
                                                                                       {"heavy", "strings[0].min_tension"}}) {
      std::string edited = text;
      edited.replace(edited.find(key), key.size(), key + "    min_tension: " + value + "\n");
      const std::string path = armModelFileWith("", "min_tension");
      std::ofstream(path) << edited;
      if (expected.empty()) {
        EXPECT_DOUBLE_EQ(loadModelDescription(path).strings[0].min_tension, 0.3);
        continue;
      }
      try {
        loadModelDescription(path);
        ADD_FAILURE() << value << " accepted";
      } catch (const MorphError& e) {
        EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
      }
    }
  }
  for (const auto& [extra, expected] :
       std::vector<std::pair<std::string, std::string>>{{"rig_limits:\n  string_x: 0.8\n", "rig_limits.string_x"},
                                                        {"rig_limits:\n  string_x: [0, x]\n", "rig_limits.string_x[1]"},
                                                        {"rig_limits:\n  elbow: [0, 1]\n", "'elbow'"},
                                                        {"rig_limits: [1, 2]\n", "rig_limits"}}) {
    try {
      loadModelDescription(armModelFileWith(extra, "bad"));
      ADD_FAILURE() << extra << " accepted";
    } catch (const MorphError& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  }
}

TEST(Constraints, ARestStateOutsideTheRigsLimitsIsRefusedBeforeAnyWork) {
  MorphConfig config = loadMorphConfig("paper_arm");
  ModelDescription d = config.model->description();
  d.rig_limits.push_back({"string_x", 0.5, 0.8});  // the hanging arm's control point is at 0.072 m
  config.model = std::make_shared<const Model>(d);
  try {
    buildMorphProblem(config, readSourceCsv(testing::packagePath("data/arm-fast-drop.csv")));
    ADD_FAILURE() << "accepted";
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("string_x = 0.0719138 m, outside its rig limit [0.5, 0.8] m"), std::string::npos)
        << e.what();
  }
}

TEST(Constraints, TheConfigChoosesTautOrBilateralStringsAndRefusesAnythingElse) {
  const std::string base = readFile(defaultConfigPath("paper_arm"));
  ASSERT_EQ(base.find("\nstrings:"), std::string::npos) << "the arm's config keeps the default";
  EXPECT_TRUE(parseMorphConfig("paper_arm", base, "test").taut_strings) << "taut by default";
  EXPECT_FALSE(parseMorphConfig("paper_arm", base + "strings: bilateral\n", "test").taut_strings);
  try {
    parseMorphConfig("paper_arm", base + "strings: slack\n", "test");
    ADD_FAILURE() << "accepted";
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("strings: must be 'taut'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("'slack'"), std::string::npos) << e.what();
  }
}

/// data/arm-fast-drop.csv: the arm raised by 1.2 rad over 0.5-1.5 s and let down in
/// 0.25 s from 2 s (4 s in all), faster than it can fall, so the bilateral optimum pushes
/// on the string.
SourceMotion fastDrop() { return readSourceCsv(testing::packagePath("data/arm-fast-drop.csv")); }

SolverResult solveFromRest(const MorphConfig& config, const MorphProblem& problem) {
  return ProntoSolver(problem, config.options)
      .solve(constantTrajectory(problem.start_time, problem.end_time, problem.initial_state,
                                Vector::Zero(problem.model->numInput())));
}

/// The arm's config with its string's min_tension set (N) and room for the barrier's phases.
MorphConfig armWithMinTension(double min_tension, int max_iterations) {
  MorphConfig config = loadMorphConfig("paper_arm");
  ModelDescription d = config.model->description();
  d.strings[0].min_tension = min_tension;
  config.model = std::make_shared<const Model>(d);
  config.options.max_iterations = max_iterations;
  return config;
}

TEST(TautStrings, AnArmLoweredFasterThanItFallsPushesWhenBilateralAndStaysTautByDefault) {
  MorphConfig taut = loadMorphConfig("paper_arm"), bilateral = taut;
  ASSERT_TRUE(taut.taut_strings) << "the arm's config keeps the default";
  // (Its barrier phases take 36 to 70 iterations as the source is rounded; the claim here
  // is convergence, with room.)
  taut.options.max_iterations = 200;
  bilateral.taut_strings = false;
  const SourceMotion motion = fastDrop();
  const MorphProblem pushing_problem = buildMorphProblem(bilateral, motion), taut_problem = buildMorphProblem(taut, motion);
  EXPECT_FALSE(pushing_problem.constraints) << "bilateral: no constraint";
  ASSERT_TRUE(taut_problem.constraints);

  const SolverResult pushing = solveFromRest(bilateral, pushing_problem);
  ASSERT_TRUE(pushing.converged()) << pushing.message;
  const SampledResult pushed = sampleResult(pushing_problem, pushing.trajectory);
  EXPECT_LT(pushed.least_tension[0], -0.5) << "the bilateral optimum pushes";
  EXPECT_FALSE(pushed.pushing_intervals[0].empty());

  const SolverResult r = solveFromRest(taut, taut_problem);
  ASSERT_TRUE(r.converged()) << r.message;
  EXPECT_GE(r.barrier_phases, 1);
  // Admissible: on the string's constraint manifold, every tension at or above
  // min_tension at the samples and between them.
  const SampledResult s = sampleResult(taut_problem, r.trajectory);
  EXPECT_LT(s.max_loop_residual, 1e-9);
  EXPECT_TRUE(s.taut_strings);
  EXPECT_GE(s.least_tension[0], 0.1) << "at " << s.least_tension_time[0] << " s";
  EXPECT_TRUE(s.below_min_tension_intervals[0].empty());
  EXPECT_GE(s.tensions.col(0).minCoeff(), 0.1);
  // The constraint costs tracking: no less than the bilateral optimum (within the
  // tolerance of each), and not much more; the barrier's share of the objective small.
  EXPECT_GE(r.cost, pushing.cost * (1.0 - 2e-6));
  EXPECT_LT(r.cost, pushing.cost * 1.05);
  EXPECT_LT(std::abs(r.constraint_cost), 0.01 * r.cost);
  // The reported cost is the tracking cost by the config's weights, the barrier apart:
  // the cost terms' shares from the samples of the resampled result (the trapezoidal
  // rule; the result's final projection moves it by 8e-4 of the cost here) add up to it.
  ASSERT_EQ(s.cost_term_running.size(), static_cast<Eigen::Index>(s.cost_term_names.size()));
  EXPECT_NEAR(s.cost_term_running.sum() + s.cost_term_terminal.sum(), r.cost, 2e-3 * r.cost);
  // Each phase's iterations lower its objective (each iterate admissible: projected).
  for (size_t i = 1; i < r.history.size(); ++i) {
    if (r.history[i].barrier_phase == r.history[i - 1].barrier_phase) {
      EXPECT_LT(r.history[i].cost, r.history[i - 1].cost) << "iteration " << r.history[i].iteration;
    }
  }
}

TEST(TautStrings, AStringThatCannotBeKeptTautEndsSayingSoWithTheLeastViolatingAdmissibleResult) {
  // min_tension 3 N on an arm that weighs 0.98 N: no motion keeps it (the hanging arm's
  // string carries 0.196 N), over the first 2.5 s of the drop.
  MorphConfig config = armWithMinTension(3.0, 300);
  config.options.barrier_extra_phases = 1;
  SourceMotion motion = fastDrop();
  const int n = 251;
  motion.times.resize(n);
  motion.positions.conservativeResize(n, Eigen::NoChange);
  const MorphProblem problem = buildMorphProblem(config, motion);
  const SolverResult r = solveFromRest(config, problem);
  EXPECT_EQ(r.status, SolverStatus::kConstraintsViolated) << r.message;
  EXPECT_NE(r.message.find("tension of 'string' >= 3 N"), std::string::npos) << r.message;
  EXPECT_FALSE(r.converged());
  ASSERT_FALSE(r.trajectory.x.empty());
  const SampledResult s = sampleResult(problem, r.trajectory);
  EXPECT_LT(s.max_loop_residual, 1e-9) << "admissible all the same";
  EXPECT_LT(s.least_tension[0], 3.0);
  EXPECT_FALSE(s.below_min_tension_intervals[0].empty());
  EXPECT_GE(r.barrier_phases, 1);
}

TEST(TautStrings, AMotionTheArmPerformsExactlyButSlackGetsTheBarrierAllTheSame) {
  // The desired motion is the rest pose held for 2 s: the bilateral optimum performs it
  // at no cost (the initial trajectory itself), but its string carries 0.196 N, below a
  // min_tension of 0.22 N. The barrier's weights scale with the tracking cost, here about
  // 0: without a floor under that scale (SolverOptions::barrier_scale_state_error) the
  // phases' objectives sat below what the integrations resolve and the solve ended at
  // once with the string at 0.196 N. (With the floor the phases end converged at
  // 0.22 N; with 0.21 N or 0.23 N they end taut to within 1e-4 N but with a violation of
  // 2e-5 N or a failed search: what is asserted is what holds for all three.)
  const MorphConfig config = armWithMinTension(0.22, 200);
  SourceMotion motion;
  motion.origin = "the rest pose held";
  motion.joints = {"shoulder", "elbow"};
  const int n = 201;
  for (int i = 0; i < n; ++i) motion.times.push_back(0.01 * i);
  motion.positions = Matrix(n, 2);
  motion.positions.col(0).setConstant(0.0);
  motion.positions.col(1).setConstant(0.5);
  const MorphProblem problem = buildMorphProblem(config, motion);
  ASSERT_TRUE(problem.constraints);
  const SolverResult r = solveFromRest(config, problem);
  ASSERT_FALSE(r.trajectory.x.empty()) << r.message;
  EXPECT_GE(r.barrier_phases, 1);
  EXPECT_GT(r.iterations, 5) << "the phases work: " << r.message;
  const SampledResult s = sampleResult(problem, r.trajectory);
  EXPECT_LT(s.max_loop_residual, 1e-9) << "admissible";
  EXPECT_GE(s.least_tension[0], 0.22 - 1e-3) << "at " << s.least_tension_time[0] << " s: " << r.message;
  EXPECT_GT(r.cost, 1e-3) << "the rest pose itself is not taut enough: the motion leaves it";
}

TEST(TautStrings, TheWavingOptimumIsTautAlreadyAndTheBarrierNeverEnters) {
  testing::WavingMorph w;
  ASSERT_TRUE(w.problem.constraints);
  const SolverResult r = solveFromRest(w.config, w.problem);
  ASSERT_TRUE(r.converged()) << r.message;
  EXPECT_EQ(r.barrier_phases, 0);
  EXPECT_EQ(r.constraint_cost, 0.0);
  EXPECT_LE(r.iterations, 13);
  EXPECT_NEAR(r.cost, 39.686, 0.005 * 39.686);
  EXPECT_GE(sampleResult(w.problem, r.trajectory).least_tension[0], 0.1);
}

TEST(RigLimits, TheWavingControlPointStaysWithinTheRigsReach) {
  testing::WavingMorph w;
  const SolverResult free = solveFromRest(w.config, w.problem);
  ASSERT_TRUE(free.converged()) << free.message;
  const int string_x = w.problem.model->configurationIndex("string_x");
  const SampledResult unlimited = sampleResult(w.problem, free.trajectory);
  EXPECT_GT(unlimited.states.col(string_x).maxCoeff(), 1.5) << "the optimum moves its control point far to the side";

  ModelDescription d = w.config.model->description();
  d.rig_limits.push_back({"string_x", -0.5, 0.8});
  MorphConfig config = w.config;
  config.model = std::make_shared<const Model>(d);
  config.options.max_iterations = 200;
  const MorphProblem problem = buildMorphProblem(config, w.motion);
  ASSERT_TRUE(problem.constraints);
  EXPECT_EQ(problem.constraints->count(), 3);
  const SolverResult r = solveFromRest(config, problem);
  ASSERT_TRUE(r.converged()) << r.message;
  const SampledResult s = sampleResult(problem, r.trajectory);
  ASSERT_EQ(s.rig_limit_margin.size(), 1);
  EXPECT_GE(s.rig_limit_margin[0], 0.0);
  EXPECT_LE(s.states.col(string_x).maxCoeff(), 0.8);
  EXPECT_GE(s.states.col(string_x).minCoeff(), -0.5);
  EXPECT_GE(s.least_tension[0], 0.1);
  EXPECT_GT(r.cost, free.cost) << "the limit costs tracking";
  EXPECT_LT(std::abs(r.constraint_cost), 0.01 * r.cost);
}

}  // namespace
}  // namespace marionette_morph
