// rostest (test/morph_action.test): the morph action server and the controller on a
// real roscore, driven by real actionlib clients.
#include <actionlib/client/simple_action_client.h>
#include <gtest/gtest.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/transform_listener.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <mutex>

#include "marionette_morph/PerformanceState.h"
#include "ros_test_helpers.hpp"

using namespace marionette_morph;
using namespace marionette_morph::rostest_helpers;
using Client = actionlib::SimpleActionClient<marionette_morph::MorphAction>;
using State = actionlib::SimpleClientGoalState;

namespace {
const char* kAction = "/morph_server/morph";

/// Collects the feedback of one goal.
struct FeedbackLog {
  std::mutex mutex;
  std::vector<MorphFeedback> items;
  void operator()(const MorphFeedbackConstPtr& f) {
    std::lock_guard<std::mutex> lock(mutex);
    items.push_back(*f);
  }
  size_t size() {
    std::lock_guard<std::mutex> lock(mutex);
    return items.size();
  }
  int lastIteration() {
    std::lock_guard<std::mutex> lock(mutex);
    return items.empty() ? -1 : items.back().iteration;
  }
};

void send(Client& client, const MorphGoal& goal, FeedbackLog* log) {
  if (log)
    client.sendGoal(goal, Client::SimpleDoneCallback(), Client::SimpleActiveCallback(),
                    [log](const MorphFeedbackConstPtr& f) { (*log)(f); });
  else
    client.sendGoal(goal);
}

bool done(Client& client, double timeout) {
  return waitFor([&] { return client.getState().isDone(); }, timeout);
}

tf2_ros::Buffer* tf_buffer = nullptr;
}  // namespace

class MorphServerTest : public ::testing::Test {
 protected:
  void SetUp() override { ASSERT_TRUE(client.waitForServer(ros::Duration(30.0))) << "no server at " << kAction; }
  Client client{kAction, true};
};

TEST_F(MorphServerTest, WavingGoalConvergesWithFeedbackEveryIterationWhileBadGoalsAreRefused) {
  // The refusals' client is connected first (the morph runs about 0.2 s).
  Client bad(kAction, true);
  ASSERT_TRUE(bad.waitForServer(ros::Duration(10.0)));
  FeedbackLog feedback;
  send(client, wavingGoal(), &feedback);
  ASSERT_TRUE(waitFor([&] { return feedback.size() >= 1; }, 30.0)) << "no feedback";

  // While it runs, every malformed goal is refused with its fault named.
  struct Case {
    std::string fault, expected;
    std::function<void(MorphGoal&)> spoil;
  };
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  const std::vector<Case> cases = {
      {"empty trajectory", "goal.source.points: empty trajectory", [](MorphGoal& g) { g.source.points.clear(); }},
      {"empty model", "goal.model: empty", [](MorphGoal& g) { g.model.clear(); }},
      {"unknown model", "goal.model: unknown model 'puppet_x' (known models: paper_arm)",
       [](MorphGoal& g) { g.model = "puppet_x"; }},
      {"unknown map", "goal.map: unknown map 'no_map'", [](MorphGoal& g) { g.map = "no_map"; }},
      {"missing joint", "missing joint 'elbow'",
       [](MorphGoal& g) {
         g.source.joint_names = {"shoulder"};
         for (auto& p : g.source.points) p.positions.resize(1);
       }},
      {"unknown joint", "unknown joint 'wrist'",
       [](MorphGoal& g) {
         g.source.joint_names.push_back("wrist");
         for (auto& p : g.source.points) p.positions.push_back(0.0);
       }},
      {"repeated joint", "goal.source.joint_names[1]: joint 'shoulder' is repeated",
       [](MorphGoal& g) { g.source.joint_names[1] = "shoulder"; }},
      {"positions do not match names", "goal.source.points[7].positions: 3 values for 2 joint names",
       [](MorphGoal& g) { g.source.points[7].positions.push_back(0.0); }},
      {"time not increasing", "goal.source.points[5].time_from_start",
       [](MorphGoal& g) { g.source.points[5].time_from_start = g.source.points[4].time_from_start; }},
      {"NaN", "goal.source.points[3].positions[1] (elbow): NaN", [&](MorphGoal& g) { g.source.points[3].positions[1] = nan; }},
      {"Inf", "goal.source.points[9].positions[0] (shoulder): Inf", [&](MorphGoal& g) { g.source.points[9].positions[0] = inf; }},
      {"horizon too long", "horizon 40.000 s is beyond the maximum 30.000 s",
       [](MorphGoal& g) {
         g.source.points.resize(41);
         for (int k = 0; k <= 40; ++k) {
           g.source.points[k].positions = {0.0, 0.5};
           g.source.points[k].time_from_start = ros::Duration(k);
         }
       }},
      {"negative iteration limit", "goal.max_iterations", [](MorphGoal& g) { g.max_iterations = -1; }},
      {"negative tolerance", "goal.tolerance", [](MorphGoal& g) { g.tolerance = -1e-3; }},
      {"unknown initial guess", "goal.initial_guess: unknown 'rest'", [](MorphGoal& g) { g.initial_guess = "rest"; }},
  };
  // The running goal must not be disturbed: after each refusal it is still running or has
  // finished on its own (it takes ~0.3 s here; it can finish
  // before the last refusals, as in one CI run in four, where a check that it was still
  // active then failed). It must still have been running at the first refusal, so the
  // refusals are tested against a running morph.
  int refused_while_running = 0;
  for (const Case& c : cases) {
    MorphGoal goal = wavingGoal(1.0);
    c.spoil(goal);
    bad.sendGoal(goal);
    ASSERT_TRUE(done(bad, 10.0)) << c.fault << ": no answer";
    EXPECT_EQ(bad.getState(), State::REJECTED) << c.fault;
    ASSERT_TRUE(bad.getResult()) << c.fault;
    EXPECT_EQ(bad.getResult()->error_code, MorphResult::INVALID_GOAL) << c.fault;
    EXPECT_NE(bad.getResult()->message.find(c.expected), std::string::npos)
        << c.fault << ": message '" << bad.getResult()->message << "' does not contain '" << c.expected << "'";
    const State running = client.getState();
    EXPECT_TRUE(running == State::ACTIVE || running == State::SUCCEEDED)
        << "the running goal was disturbed by the " << c.fault << " goal: " << running.toString();
    if (running == State::ACTIVE) ++refused_while_running;
    if (&c == &cases.front()) {
      EXPECT_EQ(running, State::ACTIVE) << "the morph ended before the first refusal: nothing concurrent was tested";
    }
  }
  std::printf("%d of %zu bad goals refused while the morph ran\n", refused_while_running, cases.size());

  ASSERT_TRUE(done(client, 240.0)) << "the waving morph did not finish";
  ASSERT_EQ(client.getState(), State::SUCCEEDED) << client.getState().getText();
  const MorphResultConstPtr result = client.getResult();
  EXPECT_EQ(result->error_code, MorphResult::SUCCESSFUL);
  EXPECT_TRUE(result->converged);
  EXPECT_LE(result->iterations, 15);
  EXPECT_LT(result->final_cost, 39.7);
  EXPECT_LT(result->max_loop_residual, 1e-9);
  ASSERT_EQ(result->trajectory.points.size(), 1001u);
  EXPECT_EQ(result->trajectory.joint_names, (std::vector<std::string>{"shoulder", "elbow", "string_x", "string_length"}));
  ASSERT_EQ(result->strings.points.size(), 1001u);
  ASSERT_EQ(result->desired.points.size(), 1001u);
  ASSERT_FALSE(result->source_skeleton.frames.empty());
  // First "queued" at place 1 (the server was idle: the worker takes it at once), then
  // one feedback per iteration (iterate 0 included), matching the cost history.
  ASSERT_FALSE(feedback.items.empty());
  EXPECT_EQ(feedback.items.front().state, "queued");
  EXPECT_EQ(feedback.items.front().queue_position, 1);
  feedback.items.erase(feedback.items.begin());
  for (const MorphFeedback& f : feedback.items) EXPECT_EQ(f.state, "running");
  ASSERT_EQ(feedback.size(), result->cost_history.size());
  for (size_t i = 0; i < feedback.items.size(); ++i) {
    EXPECT_EQ(feedback.items[i].iteration, static_cast<int>(i));
    EXPECT_DOUBLE_EQ(feedback.items[i].cost, result->cost_history[i]);
    EXPECT_TRUE(feedback.items[i].method == "steepest" || feedback.items[i].method == "newton");
    if (i > 0) {
      EXPECT_GE(feedback.items[i].elapsed, feedback.items[i - 1].elapsed);
    }
  }
  std::string methods;
  for (const auto& f : feedback.items) methods += f.method + " ";
  // The Newton phase is reached and ends the solve: the last iteration is Newton, or the
  // steepest convergence check that follows two Newton steps predicting convergence.
  ASSERT_GE(feedback.items.size(), 3u);
  const size_t n = feedback.items.size();
  EXPECT_EQ(feedback.items[n - 2].method, "newton") << "methods per iteration: " << methods;
  EXPECT_TRUE(feedback.items[n - 1].method == "newton" || feedback.items[n - 3].method == "newton")
      << "methods per iteration: " << methods;
  // The strings pull everywhere on this motion.
  for (const auto& p : result->strings.points) ASSERT_GT(p.strings[0].tension, 0.0);

  // The latched topics carry this result.
  // (The callbacks run on the spinner's thread: the pointers are shared under a mutex.)
  ros::NodeHandle nh;
  std::mutex latched_mutex;
  trajectory_msgs::JointTrajectoryConstPtr latched_in;
  StringTrajectoryConstPtr latched_strings_in;
  auto s1 = nh.subscribe<trajectory_msgs::JointTrajectory>(
      "/morph_server/admissible_trajectory", 1, [&](const trajectory_msgs::JointTrajectoryConstPtr& m) {
        std::lock_guard<std::mutex> lock(latched_mutex);
        latched_in = m;
      });
  auto s2 = nh.subscribe<StringTrajectory>("/morph_server/string_setpoints", 1, [&](const StringTrajectoryConstPtr& m) {
    std::lock_guard<std::mutex> lock(latched_mutex);
    latched_strings_in = m;
  });
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(latched_mutex);
        return latched_in && latched_strings_in;
      },
      10.0))
      << "the latched topics did not arrive";
  trajectory_msgs::JointTrajectoryConstPtr latched;
  StringTrajectoryConstPtr latched_strings;
  {
    std::lock_guard<std::mutex> lock(latched_mutex);
    latched = latched_in;
    latched_strings = latched_strings_in;
  }
  EXPECT_EQ(latched->header.stamp, result->trajectory.header.stamp);
  EXPECT_EQ(latched_strings->header.stamp, result->trajectory.header.stamp);
  EXPECT_EQ(latched->points.size(), 1001u);
  EXPECT_DOUBLE_EQ(latched->points[500].positions[0], result->trajectory.points[500].positions[0]);

  // The controller plays it: joint_states at the configured rate, every variable.
  double rate = 0.0;
  ros::NodeHandle("~").param("expected_rate", rate, 100.0);
  std::mutex joint_mutex;
  int joint_count = 0;
  sensor_msgs::JointState last_joints;
  auto s3 = nh.subscribe<sensor_msgs::JointState>("/joint_states", 100, [&](const sensor_msgs::JointStateConstPtr& m) {
    std::lock_guard<std::mutex> lock(joint_mutex);
    ++joint_count;
    last_joints = *m;
  });
  ASSERT_TRUE(waitFor([&] { std::lock_guard<std::mutex> l(joint_mutex); return joint_count > 0; }, 10.0))
      << "no joint_states from the controller";
  const ros::WallTime t0 = ros::WallTime::now();
  int c0;
  {
    std::lock_guard<std::mutex> lock(joint_mutex);
    c0 = joint_count;
  }
  waitFor([&] { return (ros::WallTime::now() - t0).toSec() >= 2.0; }, 3.0);
  {
    std::lock_guard<std::mutex> lock(joint_mutex);
    const double measured = (joint_count - c0) / (ros::WallTime::now() - t0).toSec();
    EXPECT_NEAR(measured, rate, 0.2 * rate) << "joint_states rate";
    EXPECT_EQ(last_joints.name, result->trajectory.joint_names);
  }

  // tf: the bodies (robot_state_publisher from the URDF) and the string's control
  // point (the controller), at the stamp of one joint_states message: the hand is one
  // string length away from the control point (the loop is closed in tf too).
  sensor_msgs::JointState joints;
  {
    std::lock_guard<std::mutex> lock(joint_mutex);
    joints = last_joints;
  }
  const ros::Time stamp = joints.header.stamp;
  ASSERT_TRUE(tf_buffer->canTransform("world", "hand", stamp, ros::Duration(10.0)));
  ASSERT_TRUE(tf_buffer->canTransform("model_world", "string_control_point", stamp, ros::Duration(10.0)));
  const auto hand = tf_buffer->lookupTransform("model_world", "hand", stamp);
  const auto control = tf_buffer->lookupTransform("model_world", "string_control_point", stamp);
  const double distance = std::hypot(hand.transform.translation.x - control.transform.translation.x,
                                     hand.transform.translation.y - control.transform.translation.y);
  EXPECT_NEAR(distance, joints.position[3], 1e-6) << "tf: the hand is not string_length from the control point";
  EXPECT_NEAR(control.transform.translation.x, joints.position[2], 1e-12);  // string_x
  EXPECT_NEAR(control.transform.translation.y, 0.45, 1e-12);                // on the rail

  // ~stop holds the performance where it is; ~start plays it again from the beginning.
  std::mutex state_mutex;
  PerformanceState state;
  auto s4 = nh.subscribe<PerformanceState>("/marionette_controller/state", 10, [&](const PerformanceStateConstPtr& m) {
    std::lock_guard<std::mutex> lock(state_mutex);
    state = *m;
  });
  auto stateIs = [&](const std::string& s) {
    std::lock_guard<std::mutex> lock(state_mutex);
    return state.state == s;
  };
  std_srvs::Trigger trigger;
  ASSERT_TRUE(ros::service::call("/marionette_controller/stop", trigger));
  EXPECT_TRUE(trigger.response.success) << trigger.response.message;
  ASSERT_TRUE(waitFor([&] { return stateIs(PerformanceState::STOPPED); }, 5.0));
  sensor_msgs::JointState held;
  {
    std::lock_guard<std::mutex> lock(joint_mutex);
    c0 = joint_count;
  }
  ASSERT_TRUE(waitFor([&] { std::lock_guard<std::mutex> l(joint_mutex); return joint_count >= c0 + 5; }, 5.0));
  {
    std::lock_guard<std::mutex> lock(joint_mutex);
    held = last_joints;
  }
  ASSERT_TRUE(waitFor([&] { std::lock_guard<std::mutex> l(joint_mutex); return joint_count >= c0 + 10; }, 5.0));
  {
    std::lock_guard<std::mutex> lock(joint_mutex);
    EXPECT_EQ(last_joints.position, held.position) << "a stopped performance moved";
    EXPECT_GT(last_joints.header.stamp, held.header.stamp);  // still streaming
  }
  ASSERT_TRUE(ros::service::call("/marionette_controller/start", trigger));
  EXPECT_TRUE(trigger.response.success) << trigger.response.message;
  ASSERT_TRUE(waitFor([&] { return stateIs(PerformanceState::PLAYING); }, 5.0));
  {
    std::lock_guard<std::mutex> lock(state_mutex);
    EXPECT_LT(state.time, 1.0) << "start did not restart from the beginning";
    EXPECT_DOUBLE_EQ(state.duration, 10.0);
  }
}

TEST_F(MorphServerTest, CancelIsPreemptedWithinHalfASecondWithTheBestAdmissibleTrajectory) {
  FeedbackLog feedback;
  send(client, wavingGoal(), &feedback);
  ASSERT_TRUE(waitFor([&] { return feedback.lastIteration() >= 2; }, 60.0));
  const ros::WallTime asked = ros::WallTime::now();
  client.cancelGoal();
  ASSERT_TRUE(done(client, 5.0));
  const double latency = (ros::WallTime::now() - asked).toSec();
  EXPECT_LT(latency, 0.5) << "cancel took " << latency << " s";
  std::printf("cancel latency (cancelGoal to the preempted result at the client): %.3f s\n", latency);
  EXPECT_EQ(client.getState(), State::PREEMPTED);
  const MorphResultConstPtr result = client.getResult();
  ASSERT_TRUE(result);
  EXPECT_EQ(result->error_code, MorphResult::PREEMPTED);
  EXPECT_FALSE(result->converged);
  EXPECT_NE(result->message.find("cancelled by the client"), std::string::npos) << result->message;
  EXPECT_EQ(result->trajectory.points.size(), 1001u);
  EXPECT_LT(result->max_loop_residual, 1e-9);
  ASSERT_GE(result->cost_history.size(), 3u);
  EXPECT_LE(result->final_cost, result->cost_history.front());
}

TEST_F(MorphServerTest, IterationLimitIsAbortedButCarriesTheBestAdmissibleTrajectory) {
  MorphGoal goal = wavingGoal(2.0);
  goal.max_iterations = 1;
  goal.map = "paper_arm_gentle";
  client.sendGoal(goal);
  ASSERT_TRUE(done(client, 120.0));
  EXPECT_EQ(client.getState(), State::ABORTED);
  const MorphResultConstPtr result = client.getResult();
  EXPECT_EQ(result->error_code, MorphResult::NOT_CONVERGED);
  EXPECT_FALSE(result->converged);
  EXPECT_EQ(result->iterations, 1);
  ASSERT_EQ(result->trajectory.points.size(), 201u);
  EXPECT_LT(result->max_loop_residual, 1e-9);
  EXPECT_LT(result->final_cost, result->cost_history.front());
  EXPECT_EQ(result->initial_guess, "given");  // the server's configured start
  // The gentle map halves the source's shoulder angle.
  const MorphGoal source = wavingGoal(2.0);
  EXPECT_NEAR(result->desired.points[200].positions[0], 0.5 * source.source.points[200].positions[0], 1e-9);
}

TEST_F(MorphServerTest, AStringTrackingGoalStartsFromTheStringsPlayingTheMapsMotion) {
  // The same 2 s goal from the rest start and from string tracking: both converge to
  // the same optimum, from different first iterates, the result naming its start.
  std::vector<MorphResultConstPtr> results;
  for (const char* start : {"given", "string_tracking"}) {
    MorphGoal goal = wavingGoal(2.0);
    goal.initial_guess = start;
    client.sendGoal(goal);
    ASSERT_TRUE(done(client, 120.0)) << start;
    ASSERT_EQ(client.getState(), State::SUCCEEDED) << start << ": " << client.getState().getText();
    results.push_back(client.getResult());
    EXPECT_EQ(results.back()->initial_guess, start);
    EXPECT_LT(results.back()->max_loop_residual, 1e-9) << start;
  }
  EXPECT_GT(std::abs(results[0]->cost_history.front() - results[1]->cost_history.front()), 1e-3);
  EXPECT_NEAR(results[0]->final_cost, results[1]->final_cost, 1e-4 * results[0]->final_cost);
}

int main(int argc, char** argv) { return runRosTests(argc, argv, "test_morph_action", &tf_buffer); }
