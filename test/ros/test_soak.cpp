// rostest (test/soak.test): the soak in a shortened form (test/soak/soak.hpp): three
// clients, 90 goals of every kind, against one queueing server.
#include <gtest/gtest.h>

#include "../soak/soak.hpp"
#include "ros_test_helpers.hpp"

using namespace marionette_morph;

TEST(Soak, EveryGoalEndsAsItsKindCallsForAndTheServerHoldsNoMoreAfterWarmUp) {
  soak::Settings settings;
  settings.action = "/soak_server/morph";
  settings.server_node = "/soak_server";
  settings.goals = 90;
  settings.clients = 3;
  settings.warm_up_fraction = 0.3;
  const soak::Result r = soak::run(settings);
  soak::print(r);
  EXPECT_EQ(r.sent, settings.goals);
  EXPECT_TRUE(r.wrong.empty()) << r.wrong.size() << " goals ended wrongly; the first: " << (r.wrong.empty() ? "" : r.wrong.front());
  EXPECT_GT(r.good, 0);
  EXPECT_GT(r.malformed, 0);
  EXPECT_GT(r.cancels, 0);
  EXPECT_LT(r.longest_answer_s, 5.0) << "the server did not answer a goal promptly";
  ASSERT_GT(r.server_pid, 0) << "the server's pid was not found";
  EXPECT_LT(r.end.resident_mb - r.warm.resident_mb, 5.0);
  EXPECT_LE(r.end.file_descriptors, r.warm.file_descriptors);
  EXPECT_LE(r.end.threads, r.warm.threads);
}

int main(int argc, char** argv) { return rostest_helpers::runRosTests(argc, argv, "test_soak"); }
