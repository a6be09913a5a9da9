// The source-to-marionette map and the desired trajectory it gives.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cstdlib>

#include "marionette_morph/io/model_file.hpp"
#include "marionette_morph/io/morph_job.hpp"
#include "marionette_morph/io/result_writer.hpp"
#include "marionette_morph/mapping/smoothing.hpp"
#include "marionette_morph/mapping/euler_angles.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>

#include "test_helpers.hpp"

namespace marionette_morph {
namespace {

/// The benchmark's waving formula, to regenerate the source at any rate.
double ramp(double t, double a, double b) {
  if (t <= a) return 0.0;
  if (t >= b) return 1.0;
  const double s = (t - a) / (b - a);
  return s * s * s * (10 - 15 * s + 6 * s * s);
}
SourceMotion waving(double rate) {
  SourceMotion m;
  m.origin = "generated";
  m.joints = {"shoulder", "elbow"};
  const int n = static_cast<int>(std::round(10.0 * rate)) + 1;
  m.positions.resize(n, 2);
  for (int k = 0; k < n; ++k) {
    const double t = k / rate, e = ramp(t, 0.5, 2.0) - ramp(t, 8.0, 9.5);
    m.times.push_back(t);
    m.positions(k, 0) = 1.1 * e;
    m.positions(k, 1) = 0.5 + e * (0.2 + 0.45 * std::sin(M_PI * (t - 2)));
  }
  return m;
}

TEST(PaperArmMap, AnglesTakenOverStringAboveTheTipLengthClosesTheLoop) {
  const MorphConfig config = loadMorphConfig("paper_arm");
  const Model& model = *config.model;
  const SourceMotion motion = readSourceCsv(testing::packagePath("data/waving-arm.csv"));
  const Matrix q = mapConfigurations(model, config.map, motion);
  ASSERT_EQ(q.rows(), 1001);
  for (int k = 0; k < q.rows(); k += 37) {
    const double s = motion.positions(k, 0), e = motion.positions(k, 1);
    EXPECT_DOUBLE_EQ(q(k, 0), s);
    EXPECT_DOUBLE_EQ(q(k, 1), e);
    const double tip_x = 0.15 * std::sin(s) + 0.15 * std::sin(s + e);
    const double tip_y = -0.15 * std::cos(s) - 0.15 * std::cos(s + e);
    EXPECT_NEAR(q(k, 2), tip_x, 1e-15);
    EXPECT_NEAR(q(k, 3), 0.45 - tip_y, 1e-15);
    EXPECT_LT(std::abs(constraintResidual(model, q.row(k).transpose())[0]), 1e-15);
  }
  // The neutral pose maps onto the rest pose.
  EXPECT_LT((q.row(0).transpose() - model.restState().head(4)).norm(), 1e-12);
}

TEST(DesiredTrajectory, VelocitiesAndInputsAreTheTimeDerivatives) {
  const MorphConfig config = loadMorphConfig("paper_arm");
  const SourceMotion motion = waving(100.0);
  const MorphProblem p = buildMorphProblem(config, motion);
  Vector xd(8), ud(2), xp(8), xm(8), up(2), um(2);
  const double h = 1e-5;
  for (double t = 0.3; t < 9.7; t += 0.731) {
    p.desired->evaluate(t, xd, ud);
    p.desired->evaluate(t + h, xp, up);
    p.desired->evaluate(t - h, xm, um);
    const Vector fd = (xp - xm) / (2 * h);
    EXPECT_LT((fd.head(4) - xd.tail(4)).cwiseAbs().maxCoeff(), 1e-6) << t;
    EXPECT_LT((fd.tail(2) - ud).cwiseAbs().maxCoeff(), 1e-4) << t;
  }
}

TEST(DesiredTrajectory, AnySampleRateGivesTheSameMotion) {
  const MorphConfig config = loadMorphConfig("paper_arm");
  const MorphProblem fine = buildMorphProblem(config, waving(100.0));
  const MorphProblem coarse = buildMorphProblem(config, waving(30.0));
  Vector a(8), b(8), ua(2), ub(2);
  double worst = 0.0;
  for (double t = 0.0; t <= 10.0; t += 0.01) {
    fine.desired->evaluate(t, a, ua);
    coarse.desired->evaluate(t, b, ub);
    worst = std::max(worst, (a.head(4) - b.head(4)).cwiseAbs().maxCoeff());
  }
  EXPECT_LT(worst, 2e-3);
  EXPECT_DOUBLE_EQ(coarse.end_time, 10.0);
  EXPECT_EQ(coarse.grid.size(), 1001u);  // results at 100 Hz whatever the source rate
}

TEST(DesiredTrajectory, TimesRoundedToMicrosecondsDoNotRoughenTheDesiredInputs) {
  // The waving motion at 120 Hz with its times rounded to 1 us, as a CSV with six
  // decimals has them: the spline's second derivative would turn that rounding into
  // ~1e-3 m/s^2 of desired string acceleration; the uniform times it rounds are used.
  const MorphConfig config = loadMorphConfig("paper_arm");
  const SourceMotion exact = waving(120.0);
  SourceMotion rounded = exact;
  for (double& t : rounded.times) t = std::round(t * 1e6) / 1e6;
  const MorphProblem a = buildMorphProblem(config, exact), b = buildMorphProblem(config, rounded);
  Vector xa(8), xb(8), ua(2), ub(2);
  double worst = 0.0;
  for (double t = 0.0; t <= 10.0; t += 0.001) {
    a.desired->evaluate(t, xa, ua);
    b.desired->evaluate(t, xb, ub);
    worst = std::max(worst, (ua - ub).cwiseAbs().maxCoeff());
  }
  EXPECT_LT(worst, 1e-9);
  // As given: sampling irregular beyond rounding (a tenth of the spacing), and times
  // already uniform to round-off (the shipped file's decimals).
  std::vector<double> irregular = exact.times;
  for (size_t k = 1; k + 1 < irregular.size(); k += 2) irregular[k] += 0.1 / 120.0;
  EXPECT_EQ(unroundedSampleTimes(irregular), irregular);
  const SourceMotion file = readSourceCsv(testing::packagePath("data/waving-arm.csv"));
  EXPECT_EQ(unroundedSampleTimes(file.times), file.times);
  // Rounded times come back uniform.
  const std::vector<double> restored = unroundedSampleTimes(rounded.times);
  for (size_t k = 0; k < restored.size(); ++k) ASSERT_NEAR(restored[k], k / 120.0, 1e-12) << k;
}

TEST(SourceCsv, AByteOrderMarkAndWindowsLineEndsReadAsThePlainFile) {
  // Spreadsheet programs save "CSV UTF-8" with a byte-order mark, and Windows with CRLF.
  const std::string path = testing::packagePath("data/waving-arm.csv");
  const SourceMotion plain = readSourceCsv(path);
  std::ifstream in(path);
  std::string text, line;
  while (std::getline(in, line)) text += line + "\r\n";
  const std::string marked_path = ::testing::TempDir() + "marked.csv";
  std::ofstream(marked_path) << "\xEF\xBB\xBF" << text;
  const SourceMotion marked = readSourceCsv(marked_path);
  EXPECT_EQ(marked.joints, plain.joints);
  EXPECT_EQ(marked.times, plain.times);
  EXPECT_EQ(marked.positions, plain.positions);
  std::remove(marked_path.c_str());
}

TEST(SourceCsv, ColumnsAreReadByNameInAnyOrder) {
  // pandas and spreadsheets write columns in whatever order the frame has them.
  const SourceMotion plain = parseSourceCsv("time,shoulder,elbow\n0,0.1,0.5\n0.01,0.2,0.6\n", "plain");
  const SourceMotion shuffled = parseSourceCsv("elbow,time,shoulder\n0.5,0,0.1\n0.6,0.01,0.2\n", "shuffled");
  EXPECT_EQ(shuffled.times, plain.times);
  ASSERT_EQ(shuffled.joints, (std::vector<std::string>{"elbow", "shoulder"}));
  for (int k = 0; k < 2; ++k) {
    EXPECT_EQ(shuffled.positions(k, 0), plain.positions(k, 1));
    EXPECT_EQ(shuffled.positions(k, 1), plain.positions(k, 0));
  }
  // Times must increase in their own column wherever it is.
  try {
    parseSourceCsv("elbow,time\n0.5,0.2\n0.6,0.1\n", "late");
    ADD_FAILURE() << "decreasing times were accepted";
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("late:3: field 'time': 0.1 is not after"), std::string::npos) << e.what();
  }
}

TEST(Smoothing, KeepsSlowMotionAndLinesRemovesFastNoise) {
  // 120 Hz, as the CMU recordings; a second copy with uneven sampling (dropped-frame
  // jitter) for the line, which local-linear smoothing keeps exactly, ends included.
  std::vector<double> t, uneven;
  for (int k = 0; k < 600; ++k) {
    t.push_back(k / 120.0);
    uneven.push_back(k / 120.0 + (k % 7 == 3 ? 0.002 : 0.0));
  }
  Matrix v(t.size(), 2), line(t.size(), 1);
  for (size_t k = 0; k < t.size(); ++k) {
    v(k, 0) = std::sin(2 * M_PI * 0.5 * t[k]);   // 0.5 Hz: passes
    v(k, 1) = std::sin(2 * M_PI * 40.0 * t[k]);  // 40 Hz: removed
    line(k, 0) = 0.3 + 2.0 * uneven[k];
  }
  const Matrix s = smoothSamples(t, v, 5.0);
  const Matrix l = smoothSamples(uneven, line, 5.0);
  double slow = 0, fast = 0;
  for (size_t k = 0; k < t.size(); ++k) {
    if (t[k] < 0.2 || t[k] > t.back() - 0.2) continue;  // one-sided kernels near the ends
    slow = std::max(slow, std::abs(s(k, 0) - v(k, 0)));
    fast = std::max(fast, std::abs(s(k, 1)));
  }
  EXPECT_LT((l - line).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT(slow, 0.01);
  EXPECT_LT(fast, 0.02);
  EXPECT_THROW(smoothSamples(t, v, 0.0), MorphError);
  EXPECT_THROW(smoothSamples(t, v, -1.0), MorphError);
}

TEST(Smoothing, TheConfigSmoothsTheSourceBeforeTheMapAndRejectsABadCutoff) {
  // The puppet's config smooths at 5 Hz: noise added to the CMU window's mapped joints
  // is taken out of the desired accelerations; a negative cutoff is named.
  const MorphConfig puppet = loadMorphConfig("puppet");
  EXPECT_DOUBLE_EQ(puppet.source_smoothing_hz, 5.0);
  EXPECT_DOUBLE_EQ(loadMorphConfig("paper_arm").source_smoothing_hz, 0.0);
  SourceMotion motion = readSourceMotion(testing::packagePath("data/mocap/cmu-01_01.bvh"), defaultConfigPath("puppet"), {1.0, 0.5});
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 0.01);  // 0.01 rad / m of jitter per sample
  SourceMotion noisy = motion;
  for (int i = 0; i < noisy.positions.rows(); ++i)
    for (int j = 0; j < noisy.positions.cols(); ++j) noisy.positions(i, j) += noise(rng);
  MorphConfig raw = puppet;
  raw.source_smoothing_hz = 0.0;
  auto peakAcceleration = [](const MorphConfig& config, const SourceMotion& m) {
    const MorphProblem problem = buildMorphProblem(config, m);
    Vector qdd(problem.model->numConfiguration());
    double peak = 0.0;
    for (double t : problem.grid) {
      problem.desired->evaluateAcceleration(t, qdd);
      peak = std::max(peak, qdd.head(problem.model->numDynamic()).cwiseAbs().maxCoeff());
    }
    return peak;
  };
  const double raw_peak = peakAcceleration(raw, noisy), smoothed_peak = peakAcceleration(puppet, noisy);
  std::printf("peak desired joint acceleration with 0.01 noise: raw %.0f, smoothed %.0f\n", raw_peak, smoothed_peak);
  EXPECT_LT(smoothed_peak, 0.2 * raw_peak);
  const std::string path = "/tmp/marionette_morph_bad_smoothing.yaml";
  std::ofstream(path) << "map: {joints: [{target: shoulder, source: shoulder}, {target: elbow, source: elbow}]}\n"
                         "weights:\n  position: {shoulder: 1, elbow: 1, string_x: 1, string_length: 1}\n"
                         "  velocity: {shoulder_dot: 1, elbow_dot: 1, string_x_dot: 1, string_length_dot: 1}\n"
                         "  input: {string_x_ddot: 1, string_length_ddot: 1}\nsource_smoothing_hz: -2\n";
  try {
    loadMorphConfig("paper_arm", path);
    FAIL() << "a negative cutoff was accepted";
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("source_smoothing_hz"), std::string::npos) << e.what();
  }
}

TEST(Map, UnknownTargetsAndSourcesAreNamed) {
  const MorphConfig config = loadMorphConfig("paper_arm");
  SourceMotion motion = waving(10.0);
  SourceMapDescription map = config.map;
  map.joints[0].target = "wrist";
  try {
    mapConfigurations(*config.model, map, motion);
    FAIL();
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("'wrist'"), std::string::npos) << e.what();
  }
  motion.joints[1] = "knee";
  try {
    mapConfigurations(*config.model, config.map, motion);
    FAIL();
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("missing joint 'elbow'"), std::string::npos) << e.what();
  }
}

TEST(Config, WeightsFollowTheSpecAndBadConfigsNameTheKey) {
  const MorphConfig config = loadMorphConfig("paper_arm");
  Vector q(8);
  q << 100, 100, 1, 1, 1, 1, 0.1, 0.1;
  EXPECT_EQ(config.weights.state, q);
  EXPECT_EQ(config.weights.terminal, q);
  EXPECT_EQ(config.weights.input, Eigen::Vector2d(0.01, 0.01));
  const std::string path = "/tmp/marionette_morph_bad_config.yaml";
  std::ofstream(path) << "map: {joints: []}\nweights:\n  position: {shoulder: 1, elbow: 1, string_x: 1}\n";
  try {
    loadMorphConfig("paper_arm", path);
    FAIL();
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("string_length"), std::string::npos) << e.what();
  }
}


TEST(Report, WhereTheMarionetteCouldNotFollowIsReported) {
  // The arm hanging still against the waving motion: off track while the shoulder is
  // raised (the source is at rest before 0.5 s and after 9.5 s), never outside.
  testing::WavingMorph w;
  const SampledResult s = sampleResult(w.problem, w.initial, 0.1);
  ASSERT_EQ(s.off_track_intervals.size(), 2u);
  const auto& shoulder = s.off_track_intervals[0];
  ASSERT_EQ(shoulder.size(), 1u);
  EXPECT_GT(shoulder[0].first, 0.5);
  EXPECT_LT(shoulder[0].second, 9.5);
  EXPECT_NEAR(s.max_position_error[0], 1.1, 1e-6);  // the source's full shoulder amplitude
  for (const auto& [a, b] : shoulder)
    for (size_t k = 0; k < s.times.size(); ++k) {
      const double error = std::abs(s.states(k, 0) - s.desired_states(k, 0));
      const bool inside = s.times[k] >= a - 1e-12 && s.times[k] <= b + 1e-12;
      EXPECT_EQ(inside, error > 0.1) << "t = " << s.times[k];
    }
}


TEST(Report, TheDrawingHasBonesNotTheFloatingBasesSlides) {
  // The puppet's torso floats on three prismatic joints from the world origin: drawn,
  // they were a line from the origin to the pelvis. Bones and strings only.
  const std::shared_ptr<const Model> puppet = makeModel("puppet");
  SampledResult s;
  s.times = {0.0};
  s.states = puppet->restState().transpose();
  s.desired_states = s.states;
  const std::string path = ::testing::TempDir() + "drawing.csv";
  writeDrawingCsv(path, *puppet, s);
  std::ifstream in(path);
  std::string header;
  std::getline(in, header);
  for (const char* slide : {"link_torso_x_", "link_torso_y_", "link_torso_z_"})
    EXPECT_EQ(header.find(slide), std::string::npos) << slide << " in " << header.substr(0, 300);
  for (const char* drawn : {"link_left_radius_x0", "string_left_arm_string_x0", "link_left_arm_string_hook_x0"})
    EXPECT_NE(header.find(drawn), std::string::npos) << drawn;
  std::remove(path.c_str());
}

TEST(Config, MarionetteMorphDirPointsAtAnotherPackageFolder) {
  // An installed package (or a user's own folder of models) is found through the
  // environment variable, else the source tree.
  const std::string dir = "/tmp/marionette_morph_dir_test";
  std::system(("rm -rf " + dir + " && mkdir -p " + dir + " && cp -r " + std::string(MARIONETTE_MORPH_SOURCE_DIR) +
               "/config " + std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/urdf " + dir + "/ && mv " + dir +
               "/config/paper_arm.model.yaml " + dir + "/config/my_arm.model.yaml && sed -i 's/^name: paper_arm/name: my_arm/' " +
               dir + "/config/my_arm.model.yaml").c_str());
  ::setenv("MARIONETTE_MORPH_DIR", dir.c_str(), 1);
  const std::vector<std::string> names = builtinModelNames();
  ::unsetenv("MARIONETTE_MORPH_DIR");
  EXPECT_NE(std::find(names.begin(), names.end(), "my_arm"), names.end());
  EXPECT_EQ(std::find(names.begin(), names.end(), "paper_arm"), names.end());
  EXPECT_EQ(packageDirectory(), std::string(MARIONETTE_MORPH_SOURCE_DIR));
  std::system(("rm -rf " + dir).c_str());
}


TEST(EulerAngles, PrincipalAnglesReproduceTheRotation) {
  std::srand(11);
  for (int trial = 0; trial < 200; ++trial) {
    const Matrix3 r = Eigen::Quaterniond::UnitRandom().toRotationMatrix();
    const Vector3 a = zyxAngles(r);
    EXPECT_LT((zyxRotation(a) - r).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LE(std::abs(a[1]), M_PI / 2 + 1e-12);
  }
  // On the singular set: c = 0, a carries the defined difference.
  const Matrix3 locked = zyxRotation(Vector3(0.7, M_PI / 2, 0.2));
  EXPECT_LT((zyxRotation(zyxAngles(locked)) - locked).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_EQ(zyxAngles(locked)[2], 0.0);
}

TEST(EulerAngles, AwayFromTheSingularSetTheContinuationIsTheNearestExactSolution) {
  // A smooth path with b within 60 degrees: the continued angles are exact (to the
  // damping's lag), unwrapped past +-pi, and equal to the path's own angles.
  Vector3 previous(3.0, 0.2, -3.0);
  double largest_error = 0.0;
  for (int k = 1; k <= 600; ++k) {
    const double t = k / 120.0;
    const Vector3 truth(3.0 + 0.8 * t, 0.2 + 0.8 * std::sin(t), -3.0 - 0.9 * t);  // a and c leave (-pi, pi]
    const Vector3 a = continuedZyxAngles(zyxRotation(truth), previous);
    largest_error = std::max(largest_error, (a - truth).cwiseAbs().maxCoeff());
    previous = a;
  }
  EXPECT_LT(largest_error, 2e-3);
  // Undamped it is exact.
  previous = Vector3(3.0, 0.2, -3.0);
  for (int k = 1; k <= 600; ++k) {
    const double t = k / 120.0;
    const Vector3 truth(3.0 + 0.8 * t, 0.2 + 0.8 * std::sin(t), -3.0 - 0.9 * t);
    previous = continuedZyxAngles(zyxRotation(truth), previous, 0.0);
    EXPECT_LT((previous - truth).cwiseAbs().maxCoeff(), 1e-9) << k;
  }
}

}  // namespace
}  // namespace marionette_morph
