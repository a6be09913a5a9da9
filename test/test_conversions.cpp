// The ROS layer's math and conversions, without a master: goal validators, message
// round trips, configuration from ROS parameters, and the controller's interpolation.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "marionette_morph/ros/conversions.hpp"
#include "marionette_morph/ros/performance.hpp"
#include "test_helpers.hpp"

using namespace marionette_morph;

namespace {
trajectory_msgs::JointTrajectory goodSource() {
  trajectory_msgs::JointTrajectory t;
  t.joint_names = {"shoulder", "elbow"};
  for (int k = 0; k < 5; ++k) {
    trajectory_msgs::JointTrajectoryPoint p;
    p.positions = {0.1 * k, 0.5};
    p.time_from_start = ros::Duration(0.1 * k);
    t.points.push_back(p);
  }
  return t;
}

std::string errorOf(const trajectory_msgs::JointTrajectory& t) {
  try {
    readSourceMotionMsg(t, "goal.source");
  } catch (const MorphError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(ReadSourceMotionMsg, GoodTrajectoryIsRead) {
  const SourceMotion m = readSourceMotionMsg(goodSource(), "goal.source");
  ASSERT_EQ(m.joints.size(), 2u);
  ASSERT_EQ(m.times.size(), 5u);
  EXPECT_DOUBLE_EQ(m.times[3], 0.3);
  EXPECT_DOUBLE_EQ(m.positions(4, 0), 0.4);
}

TEST(ReadSourceMotionMsg, EachFaultIsNamed) {
  auto t = goodSource();
  t.points.clear();
  EXPECT_NE(errorOf(t).find("goal.source.points: empty trajectory"), std::string::npos) << errorOf(t);
  t = goodSource();
  t.joint_names.clear();
  EXPECT_NE(errorOf(t).find("goal.source.joint_names: empty"), std::string::npos) << errorOf(t);
  t = goodSource();
  t.joint_names = {"shoulder", "shoulder"};
  EXPECT_NE(errorOf(t).find("joint_names[1]: joint 'shoulder' is repeated"), std::string::npos) << errorOf(t);
  t = goodSource();
  t.points[2].positions.push_back(1.0);
  EXPECT_NE(errorOf(t).find("points[2].positions: 3 values for 2 joint names"), std::string::npos) << errorOf(t);
  t = goodSource();
  t.points[3].time_from_start = t.points[2].time_from_start;
  EXPECT_NE(errorOf(t).find("points[3].time_from_start"), std::string::npos) << errorOf(t);
  EXPECT_NE(errorOf(t).find("strictly increasing"), std::string::npos) << errorOf(t);
  t = goodSource();
  t.points[1].positions[1] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(errorOf(t).find("points[1].positions[1] (elbow): NaN"), std::string::npos) << errorOf(t);
  t = goodSource();
  t.points[4].positions[0] = std::numeric_limits<double>::infinity();
  EXPECT_NE(errorOf(t).find("points[4].positions[0] (shoulder): Inf"), std::string::npos) << errorOf(t);
  t = goodSource();
  t.points[0].velocities = {0.0};
  EXPECT_NE(errorOf(t).find("points[0].velocities: 1 values for 2 joint names"), std::string::npos) << errorOf(t);
  t = goodSource();
  t.points.resize(1);
  EXPECT_NE(errorOf(t).find("at least two points"), std::string::npos) << errorOf(t);
}

TEST(ReadJointStateMsgs, JointsInAnyOrderAndTimesFromStart) {
  std::vector<sensor_msgs::JointState> msgs(3);
  for (int k = 0; k < 3; ++k) {
    msgs[k].name = k == 1 ? std::vector<std::string>{"elbow", "shoulder"} : std::vector<std::string>{"shoulder", "elbow"};
    msgs[k].position = k == 1 ? std::vector<double>{0.5, 0.2} : std::vector<double>{0.1 * k, 0.5};
  }
  const SourceMotion m = readJointStateMsgs(msgs, {10.0, 10.1, 10.2}, "bag");
  EXPECT_NEAR(m.times[2], 0.2, 1e-12);
  EXPECT_DOUBLE_EQ(m.positions(1, 0), 0.2);  // shoulder
  EXPECT_DOUBLE_EQ(m.positions(1, 1), 0.5);  // elbow
  msgs[2].name = {"shoulder", "wrist"};
  try {
    readJointStateMsgs(msgs, {10.0, 10.1, 10.2}, "bag");
    FAIL() << "an unknown joint was accepted";
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("bag message 2.name[1]: joint 'wrist'"), std::string::npos) << e.what();
  }
}

TEST(ResultMessages, AdmissibleDesiredAndStringsRoundTrip) {
  marionette_morph::testing::WavingMorph w;
  const Model& model = *w.problem.model;
  const SampledResult s = sampleResult(w.problem, w.initial);  // the hanging arm: admissible
  MorphResult msg;
  msg.trajectory = createAdmissibleTrajectoryMsg(model, s, ros::Time(5.0), "model_world");
  msg.desired = createDesiredTrajectoryMsg(model, s, ros::Time(5.0), "model_world");
  msg.strings = createStringTrajectoryMsg(model, s, ros::Time(5.0), "model_world");
  ASSERT_EQ(msg.trajectory.joint_names, model.configurationNames());
  ASSERT_EQ(msg.strings.points.size(), s.times.size());
  const StringState& st = msg.strings.points[0].strings[0];
  EXPECT_EQ(st.name, "string");
  EXPECT_DOUBLE_EQ(st.control_point.x, s.states(0, 2));   // string_x
  EXPECT_DOUBLE_EQ(st.control_point.y, 0.45);             // the rail
  EXPECT_DOUBLE_EQ(st.length, s.states(0, 3));
  EXPECT_NEAR(st.tension, 0.04 * 9.81 / 2, 1e-6);
  EXPECT_DOUBLE_EQ(st.min_tension, 0.1);  // the model's
  EXPECT_DOUBLE_EQ(st.tension_margin, st.tension - 0.1);
  // The hook hangs string_length below the control point (the loop is closed).
  EXPECT_NEAR(std::hypot(st.hook.x - st.control_point.x, st.hook.y - st.control_point.y), st.length, 1e-12);
  const SampledResult back = readResultMsg(model, msg);
  EXPECT_LT((back.states - s.states).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT((back.inputs - s.inputs).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT((back.tensions - s.tensions).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT((back.desired_states - s.desired_states).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT((back.desired_inputs - s.desired_inputs).cwiseAbs().maxCoeff(), 1e-15);
  msg.trajectory.joint_names[1] = "wrist";
  EXPECT_THROW(readResultMsg(model, msg), MorphError);
}

TEST(ResultMessages, StringsAreColouredByTheirTensionMargin) {
  // Red at (and below) min_tension, green from max(10 min_tension, 1 N) above it,
  // yellow between; a margin that is not a number is red.
  for (const double margin : {-5.0, 0.0, std::nan("")}) {
    const std_msgs::ColorRGBA c = createTensionMarginColor(margin, 0.1);
    EXPECT_FLOAT_EQ(c.r, 1.0f) << margin;
    EXPECT_LT(c.g, 0.2f) << margin;
  }
  const std_msgs::ColorRGBA half = createTensionMarginColor(0.5, 0.1), full = createTensionMarginColor(1.0, 0.1);
  EXPECT_GT(half.r, 0.9f);
  EXPECT_GT(half.g, 0.8f) << "yellow halfway";
  EXPECT_LT(full.r, 0.2f);
  EXPECT_GT(full.g, 0.7f) << "green at 1 N above 0.1 N";
  EXPECT_EQ(createTensionMarginColor(50.0, 3.0).r, createTensionMarginColor(30.0, 3.0).r) << "green from 30 N above 3 N";
  EXPECT_GT(createTensionMarginColor(15.0, 3.0).r, 0.9f);
}

TEST(ParameterConfig, RosParametersGoThroughTheYamlParser) {
  XmlRpc::XmlRpcValue root, map, joint, weights, position, velocity, input, optimizer;
  joint["target"] = "shoulder";
  joint["source"] = "shoulder";
  joint["scale"] = 2.0;
  map["name"] = "from_params";
  map["joints"][0] = joint;
  root["map"] = map;
  for (const char* n : {"shoulder", "elbow", "string_x", "string_length"}) position[n] = 1;  // ints are fine
  for (const char* n : {"shoulder_dot", "elbow_dot", "string_x_dot", "string_length_dot"}) velocity[n] = 0.5;
  input["string_x_ddot"] = 0.01;
  input["string_length_ddot"] = 0.01;
  weights["position"] = position;
  weights["velocity"] = velocity;
  weights["input"] = input;
  root["weights"] = weights;
  optimizer["max_iterations"] = 7;
  root["optimizer"] = optimizer;
  const MorphConfig c = parseMorphConfig("paper_arm", xmlRpcToYaml(root), "/morph_server/models/paper_arm");
  EXPECT_EQ(c.map.name, "from_params");
  EXPECT_DOUBLE_EQ(c.map.joints[0].scale, 2.0);
  EXPECT_DOUBLE_EQ(c.weights.state[1], 1.0);
  EXPECT_DOUBLE_EQ(c.weights.state[5], 0.5);
  EXPECT_EQ(c.options.max_iterations, 7);
  root["optimizer"]["no_such_option"] = 1;
  try {
    parseMorphConfig("paper_arm", xmlRpcToYaml(root), "/morph_server/models/paper_arm");
    FAIL() << "an unknown option was accepted";
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("/morph_server/models/paper_arm"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("no_such_option"), std::string::npos) << e.what();
  }
}

TEST(ParameterConfig, MapsAreChosenByName) {
  MorphConfig c = loadMorphConfig("paper_arm");
  EXPECT_EQ(c.map.name, "paper_arm_direct");
  c.selectMap("paper_arm_gentle");
  EXPECT_EQ(c.map.name, "paper_arm_gentle");
  EXPECT_DOUBLE_EQ(c.map.joints[0].scale, 0.5);
  c.selectMap("paper_arm_direct");
  EXPECT_EQ(c.map.name, "paper_arm_direct");
  try {
    c.selectMap("nope");
    FAIL();
  } catch (const MorphError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown map 'nope'"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("paper_arm_gentle"), std::string::npos);
  }
}

TEST(Performance, HermiteInterpolationIsExactForCubicsAndClampsAtTheEnds) {
  // q(t) = t^3 - t sampled with exact velocities: the Hermite cubic reproduces it.
  trajectory_msgs::JointTrajectory traj;
  traj.header.stamp = ros::Time(1.0);
  traj.joint_names = {"a"};
  StringTrajectory strings;
  strings.header.stamp = traj.header.stamp;
  for (int k = 0; k <= 4; ++k) {
    const double t = 0.25 * k;
    trajectory_msgs::JointTrajectoryPoint p;
    p.time_from_start = ros::Duration(t);
    p.positions = {t * t * t - t};
    p.velocities = {3 * t * t - 1};
    traj.points.push_back(p);
    StringTrajectoryPoint sp;
    sp.time_from_start = p.time_from_start;
    StringState s;
    s.name = "string";
    s.length = 1.0 + t;
    s.length_rate = 1.0;
    s.tension = t;
    sp.strings.push_back(s);
    strings.points.push_back(sp);
  }
  const Performance perf(traj, strings);
  EXPECT_DOUBLE_EQ(perf.duration(), 1.0);
  sensor_msgs::JointState js;
  for (double t : {0.0, 0.1, 0.33, 0.5, 0.77, 1.0}) {
    perf.sampleJoints(t, js);
    EXPECT_NEAR(js.position[0], t * t * t - t, 1e-12) << t;
    EXPECT_NEAR(js.velocity[0], 3 * t * t - 1, 1e-12) << t;
  }
  perf.sampleJoints(5.0, js);  // past the end: holds the last sample
  EXPECT_NEAR(js.position[0], 0.0, 1e-12);
  std::vector<StringState> s;
  perf.sampleStrings(0.6, s);
  EXPECT_NEAR(s[0].length, 1.6, 1e-12);
  EXPECT_NEAR(s[0].tension, 0.6, 1e-12);
  // Messages from different morph results do not make a performance.
  strings.header.stamp = ros::Time(2.0);
  EXPECT_THROW(Performance(traj, strings), MorphError);
}

TEST(ReadSkeletonMsg, GoodSkeletonsAreReadAndFaultsNamed) {
  SkeletonTrajectory msg;
  msg.point_names = {"a", "b"};
  msg.segments = {0, 1};
  for (int k = 0; k < 3; ++k) {
    SkeletonFrame f;
    f.time_from_start = ros::Duration(0.1 * k);
    f.points.resize(2);
    f.points[1].z = -1.0;
    msg.frames.push_back(f);
  }
  const Skeleton s = readSkeletonMsg(msg, "goal.source_skeleton");
  EXPECT_EQ(s.frames.size(), 3u);
  EXPECT_DOUBLE_EQ(s.frames[2][1].z(), -1.0);
  auto errorOf = [](const SkeletonTrajectory& m) {
    try {
      readSkeletonMsg(m, "goal.source_skeleton");
    } catch (const MorphError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  SkeletonTrajectory bad = msg;
  bad.segments = {0, 2};
  EXPECT_NE(errorOf(bad).find("goal.source_skeleton.segments[0]: index past the 2 points"), std::string::npos) << errorOf(bad);
  bad = msg;
  bad.frames[1].points.pop_back();
  EXPECT_NE(errorOf(bad).find("goal.source_skeleton.frames[1].points: 1 points for 2 names"), std::string::npos);
  bad = msg;
  bad.frames[2].time_from_start = bad.frames[1].time_from_start;
  EXPECT_NE(errorOf(bad).find("frames[2].time_from_start"), std::string::npos);
  bad = msg;
  bad.frames[0].points[0].x = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(errorOf(bad).find("frames[0].points: NaN or Inf"), std::string::npos);
}
