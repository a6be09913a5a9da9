// rostest (test/goal_policy.test): what several clients of one morph server see. The
// queueing server runs goals one after another (one may wait, a third is refused) and
// ends a cancelled waiting goal at once; the preempting one stops a running goal for a
// newer one. Wall-time budgets and goal names that are paths are tested on the first.
#include <actionlib/client/simple_action_client.h>
#include <gtest/gtest.h>

#include <memory>
#include <mutex>
#include <vector>

#include "ros_test_helpers.hpp"

using namespace marionette_morph;
using namespace marionette_morph::rostest_helpers;
using Client = actionlib::SimpleActionClient<marionette_morph::MorphAction>;
using State = actionlib::SimpleClientGoalState;

namespace {
const char* kQueue = "/queue_server/morph";
const char* kPreempt = "/preempt_server/morph";

/// A client with the feedback of its goal, and when its goal ended.
struct Tracked {
  explicit Tracked(const char* action) : client(action, true) {}
  Client client;
  std::mutex mutex;
  std::vector<MorphFeedback> feedback;
  ros::WallTime finished;

  void send(const MorphGoal& goal) {
    {
      std::lock_guard<std::mutex> lock(mutex);
      feedback.clear();
    }
    client.sendGoal(
        goal,
        [this](const State&, const MorphResultConstPtr&) {
          std::lock_guard<std::mutex> lock(mutex);
          finished = ros::WallTime::now();
        },
        Client::SimpleActiveCallback(),
        [this](const MorphFeedbackConstPtr& f) {
          std::lock_guard<std::mutex> lock(mutex);
          feedback.push_back(*f);
        });
  }
  bool saw(const std::string& state) {
    std::lock_guard<std::mutex> lock(mutex);
    for (const MorphFeedback& f : feedback)
      if (f.state == state) return true;
    return false;
  }
  std::vector<MorphFeedback> feedbackSoFar() {
    std::lock_guard<std::mutex> lock(mutex);
    return feedback;
  }
  bool done(double timeout) {
    return waitFor([&] { return client.getState().isDone(); }, timeout);
  }
  ros::WallTime finishedAt() {
    std::lock_guard<std::mutex> lock(mutex);
    return finished;
  }
};

std::unique_ptr<Tracked> connected(const char* action) {
  auto t = std::make_unique<Tracked>(action);
  EXPECT_TRUE(t->client.waitForServer(ros::Duration(30.0))) << "no server at " << action;
  return t;
}
}  // namespace

TEST(GoalPolicy, QueuedGoalsRunInArrivalOrderAndAGoalBeyondTheQueueIsRefused) {
  auto first = connected(kQueue), second = connected(kQueue), third = connected(kQueue);
  first->send(repeatedWavingGoal(8));  // about 2 s
  ASSERT_TRUE(waitFor([&] { return first->saw("running"); }, 60.0));
  second->send(wavingGoal(2.0));
  ASSERT_TRUE(waitFor([&] { return second->saw("queued"); }, 10.0));
  ASSERT_EQ(first->client.getState(), State::ACTIVE) << "the first goal ended before the second was queued";
  {
    const std::vector<MorphFeedback> queued = second->feedbackSoFar();
    EXPECT_EQ(queued.front().state, "queued");
    EXPECT_EQ(queued.front().queue_position, 1);
  }
  // One goal waits at most (max_queued_goals 1): the third is refused, naming the limit.
  third->send(wavingGoal(2.0));
  ASSERT_TRUE(third->done(10.0));
  EXPECT_EQ(third->client.getState(), State::REJECTED);
  EXPECT_EQ(third->client.getResult()->error_code, MorphResult::SERVER_BUSY);
  EXPECT_NE(third->client.getResult()->message.find("max_queued_goals"), std::string::npos)
      << third->client.getResult()->message;
  // Neither running nor waiting goal was disturbed: both succeed, in arrival order.
  ASSERT_TRUE(first->done(120.0));
  EXPECT_EQ(first->client.getState(), State::SUCCEEDED) << first->client.getState().getText();
  ASSERT_TRUE(second->done(120.0));
  EXPECT_EQ(second->client.getState(), State::SUCCEEDED) << second->client.getState().getText();
  EXPECT_LE(first->finishedAt(), second->finishedAt());
  // The waiting goal started only after the first ended: its feedback is queued, then running.
  const std::vector<MorphFeedback> log = second->feedbackSoFar();
  ASSERT_GE(log.size(), 2u);
  EXPECT_EQ(log.front().state, "queued");
  EXPECT_EQ(log.back().state, "running");
  for (size_t k = 1; k < log.size(); ++k) {
    if (log[k - 1].state == "running") {
      EXPECT_EQ(log[k].state, "running") << "queued again after running";
    }
  }
  EXPECT_EQ(second->client.getResult()->trajectory.points.size(), 201u);
}

TEST(GoalPolicy, ACancelledWaitingGoalEndsAtOnceAndTheRunningOneGoesOn) {
  auto running = connected(kQueue), waiting = connected(kQueue);
  running->send(repeatedWavingGoal(8));
  ASSERT_TRUE(waitFor([&] { return running->saw("running"); }, 60.0));
  waiting->send(wavingGoal(2.0));
  ASSERT_TRUE(waitFor([&] { return waiting->saw("queued"); }, 10.0));
  const ros::WallTime asked = ros::WallTime::now();
  waiting->client.cancelGoal();
  ASSERT_TRUE(waiting->done(5.0));
  const double latency = (ros::WallTime::now() - asked).toSec();
  EXPECT_LT(latency, 0.5) << "a waiting goal's cancel took " << latency << " s";
  EXPECT_EQ(waiting->client.getState(), State::PREEMPTED);
  EXPECT_NE(waiting->client.getResult()->message.find("while queued"), std::string::npos)
      << waiting->client.getResult()->message;
  EXPECT_FALSE(waiting->saw("running"));
  EXPECT_EQ(running->client.getState(), State::ACTIVE) << "the running goal was disturbed";
  ASSERT_TRUE(running->done(120.0));
  EXPECT_EQ(running->client.getState(), State::SUCCEEDED) << running->client.getState().getText();
}

TEST(GoalPolicy, AGoalOverItsWallTimeEndsWithTheBestAdmissibleTrajectory) {
  auto client = connected(kQueue);
  MorphGoal goal = repeatedWavingGoal(8);
  goal.max_wall_time = 0.5;  // the morph takes about 2 s
  const ros::WallTime sent = ros::WallTime::now();
  client->send(goal);
  ASSERT_TRUE(client->done(60.0));
  const double took = (ros::WallTime::now() - sent).toSec();
  EXPECT_EQ(client->client.getState(), State::ABORTED);
  const MorphResultConstPtr result = client->client.getResult();
  EXPECT_EQ(result->error_code, MorphResult::TIME_LIMIT) << result->message;
  EXPECT_NE(result->message.find("max_wall_time"), std::string::npos) << result->message;
  EXPECT_LT(took, 0.5 + 10.0) << "the budget was not kept";
  EXPECT_GE(result->wall_time, 0.5);
  // The best admissible iterate so far, if the first projection had finished.
  if (!result->trajectory.points.empty()) {
    EXPECT_EQ(result->trajectory.points.size(), 8001u);
    EXPECT_LT(result->max_loop_residual, 1e-9);
  }
  // More than the server's budget (30 s) is refused, naming the parameter.
  goal.max_wall_time = 100.0;
  client->send(goal);
  ASSERT_TRUE(client->done(10.0));
  EXPECT_EQ(client->client.getState(), State::REJECTED);
  EXPECT_NE(client->client.getResult()->message.find("queue_server/max_wall_time"), std::string::npos)
      << client->client.getResult()->message;
}

TEST(GoalPolicy, ModelAndMapNamesThatArePathsAndSourcesBeyondTheLimitsAreRefused) {
  auto client = connected(kQueue);
  client->send(repeatedWavingGoal(9));  // 9001 points over 90 s: within max_horizon (100 s)
  ASSERT_TRUE(client->done(10.0));
  EXPECT_EQ(client->client.getState(), State::REJECTED);
  EXPECT_NE(client->client.getResult()->message.find(
                "goal.source.points: 9001 points are beyond the limit of 8500 (parameter /queue_server/max_source_points)"),
            std::string::npos)
      << client->client.getResult()->message;
  struct Case {
    const char* model;
    const char* map;
    const char* field;
  };
  for (const Case& c : {Case{"../paper_arm", "", "goal.model"}, Case{"/etc/passwd", "", "goal.model"},
                        Case{"paper_arm", "../../config/paper_arm", "goal.map"}}) {
    MorphGoal goal = wavingGoal(1.0);
    goal.model = c.model;
    goal.map = c.map;
    client->send(goal);
    ASSERT_TRUE(client->done(10.0)) << c.model << " " << c.map;
    EXPECT_EQ(client->client.getState(), State::REJECTED) << c.model << " " << c.map;
    const std::string message = client->client.getResult()->message;
    EXPECT_EQ(message.rfind(std::string(c.field) + ":", 0), 0u) << message;
    EXPECT_NE(message.find("never a path"), std::string::npos) << message;
  }
}

TEST(GoalPolicy, APreemptingServerStopsTheRunningGoalForTheNewOne) {
  auto first = connected(kPreempt), second = connected(kPreempt);
  first->send(repeatedWavingGoal(8));
  ASSERT_TRUE(waitFor([&] { return first->saw("running"); }, 60.0));
  ASSERT_EQ(first->client.getState(), State::ACTIVE) << "the first goal ended before the second was sent";
  second->send(wavingGoal(2.0));
  ASSERT_TRUE(first->done(5.0));
  EXPECT_EQ(first->client.getState(), State::PREEMPTED);
  EXPECT_NE(first->client.getResult()->message.find("preempted by a newer goal"), std::string::npos)
      << first->client.getResult()->message;
  EXPECT_FALSE(first->client.getResult()->trajectory.points.empty());
  ASSERT_TRUE(second->done(120.0));
  EXPECT_EQ(second->client.getState(), State::SUCCEEDED) << second->client.getState().getText();
  EXPECT_EQ(second->client.getResult()->trajectory.points.size(), 201u);
}

int main(int argc, char** argv) { return runRosTests(argc, argv, "test_goal_policy"); }
