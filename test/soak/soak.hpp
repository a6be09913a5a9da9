// A soak of one morph server: several clients, each on its own thread with its own
// actionlib client, send goals one after another, mixing good short arm motions,
// malformed goals and cancels (of a waiting or a running goal). Every goal must reach
// the terminal state its kind calls for, the server must answer every goal promptly,
// and its resident memory, file descriptors and threads (read from /proc) must not
// grow once it is warm. Used by the soak program (test/soak/soak_main.cpp, by hand) and
// in a shortened form by a rostest (test/soak.test).
#pragma once

#include <actionlib/client/simple_action_client.h>
#include <dirent.h>
#include <ros/network.h>
#include <ros/ros.h>
#include <xmlrpcpp/XmlRpcClient.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <fstream>
#include <limits>
#include <mutex>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "marionette_morph/MorphAction.h"
#include "../ros/ros_test_helpers.hpp"

namespace marionette_morph {
namespace soak {

struct Settings {
  std::string action = "/morph_server/morph";
  std::string server_node = "/morph_server";  ///< whose /proc figures are read
  int goals = 500;                            ///< over all clients
  int clients = 3;
  double warm_up_fraction = 0.2;  ///< the figures' baseline is taken after this share of the goals
  unsigned seed = 1;
};

/// What a server process holds, from /proc/<pid>.
struct ProcessFigures {
  double resident_mb = 0.0;
  int file_descriptors = 0;
  int threads = 0;
};

struct Result {
  int sent = 0, good = 0, malformed = 0, cancels = 0;
  int succeeded = 0, rejected = 0, preempted = 0;
  std::vector<std::string> wrong;  ///< goals that ended otherwise than their kind calls for
  double longest_answer_s = 0.0;   ///< sendGoal to the goal's first state change (accepted or rejected)
  double seconds = 0.0;
  int server_pid = -1;
  ProcessFigures warm, end;
  double peak_resident_mb = 0.0;
};

/// The pid of a node, asked over its XML-RPC slave API (getPid); -1 if unknown.
inline int nodePid(const std::string& node) {
  XmlRpc::XmlRpcValue request, response, payload;
  request[0] = ros::this_node::getName();
  request[1] = node;
  if (!ros::master::execute("lookupNode", request, response, payload, false)) return -1;
  const std::string uri = payload;
  std::string host;
  uint32_t port = 0;
  if (!ros::network::splitURI(uri, host, port)) return -1;
  XmlRpc::XmlRpcClient client(host.c_str(), static_cast<int>(port), "/");
  XmlRpc::XmlRpcValue args, answer;
  args[0] = ros::this_node::getName();
  if (!client.execute("getPid", args, answer) || answer.getType() != XmlRpc::XmlRpcValue::TypeArray || answer.size() < 3)
    return -1;
  return static_cast<int>(answer[2]);
}

inline ProcessFigures processFigures(int pid) {
  ProcessFigures f;
  const std::string dir = "/proc/" + std::to_string(pid);
  std::ifstream status(dir + "/status");
  for (std::string line; std::getline(status, line);) {
    std::istringstream in(line);
    std::string key;
    in >> key;
    if (key == "VmRSS:") {
      double kb = 0;
      in >> kb;
      f.resident_mb = kb / 1024.0;
    } else if (key == "Threads:") {
      in >> f.threads;
    }
  }
  if (DIR* d = ::opendir((dir + "/fd").c_str())) {
    while (const dirent* e = ::readdir(d))
      if (e->d_name[0] != '.') ++f.file_descriptors;
    ::closedir(d);
  }
  return f;
}

/// A malformed goal of kind `k` (cycled), spoilt from a good one (at least 21 points),
/// and the start of the message its refusal names.
inline MorphGoal malformedGoal(int k, const MorphGoal& good, std::string& expected) {
  MorphGoal goal = good;
  switch (k % 7) {
    case 0: goal.source.points[7].positions[1] = std::numeric_limits<double>::quiet_NaN(); expected = "goal.source.points[7].positions[1]"; break;
    case 1: goal.source.joint_names[0] = "wrist"; expected = "goal.source"; break;
    case 2: goal.source.points[20].time_from_start = goal.source.points[19].time_from_start; expected = "goal.source.points[20].time_from_start"; break;
    case 3: goal.model = "violin"; expected = "goal.model: unknown model"; break;
    case 4: goal.model = "../config/paper_arm"; expected = "goal.model: '../config/paper_arm' is not a model name"; break;
    case 5: goal.source.points.resize(1); expected = "goal.source.points: needs at least two points"; break;
    default: goal.source.points.back().time_from_start = ros::Duration(1e6); expected = "goal.source: horizon"; break;
  }
  return goal;
}

inline Result run(const Settings& settings) {
  using Client = actionlib::SimpleActionClient<MorphAction>;
  using State = actionlib::SimpleClientGoalState;
  Result result;
  result.server_pid = nodePid(settings.server_node);
  // Good goals of 1 and 2 s of the waving motion (morphed in tens of ms), and the one the
  // malformed ones are spoilt from: read once, copied per goal.
  const MorphGoal one_second = rostest_helpers::wavingGoal(1.0), two_seconds = rostest_helpers::wavingGoal(2.0),
                  half_second = rostest_helpers::wavingGoal(0.5);
  std::mutex mutex;  // guards result
  std::atomic<int> next{0};
  const int warm_at = std::max(1, static_cast<int>(settings.warm_up_fraction * settings.goals));
  std::atomic<bool> warm_taken{false};
  const ros::WallTime start = ros::WallTime::now();
  auto sample = [&](bool warm) {
    if (result.server_pid <= 0) return;
    const ProcessFigures f = processFigures(result.server_pid);
    std::lock_guard<std::mutex> lock(mutex);
    result.peak_resident_mb = std::max(result.peak_resident_mb, f.resident_mb);
    if (warm) result.warm = f;
    else result.end = f;
  };
  // The end figures are read while every client is still connected, as at warm-up (a
  // client that leaves closes its connections; roscpp then starts a retry-timer thread).
  std::mutex end_mutex;
  std::condition_variable end_changed;
  int clients_done = 0;
  bool end_taken = false;
  auto wait_for_end = [&] {
    std::unique_lock<std::mutex> lock(end_mutex);
    ++clients_done;
    end_changed.notify_all();
    end_changed.wait(lock, [&] { return end_taken; });
  };
  auto client_loop = [&](int id) {
    Client client(settings.action, true);
    if (!client.waitForServer(ros::Duration(30.0))) {
      {
        std::lock_guard<std::mutex> lock(mutex);
        result.wrong.push_back("client " + std::to_string(id) + ": no server at " + settings.action);
      }
      wait_for_end();
      return;
    }
    std::mt19937 random(settings.seed + id);
    for (int k = next++; k < settings.goals && ros::ok(); k = next++) {
      if (k >= warm_at && !warm_taken.exchange(true)) sample(true);
      // Kinds: 60 % good, 25 % malformed, 15 % cancelled; the first goals take every
      // kind in turn (the server's lazily made parts, such as roscpp's steady-timer
      // thread, then exist before the baseline is read).
      const int roll = k < 8 ? (k % 4 == 0 ? 0 : k % 4 == 1 ? 12 : 17 + k % 2) : static_cast<int>(random() % 20);
      const char* kind = roll < 12 ? "good" : roll < 17 ? "malformed" : "cancel";
      std::string expected;
      const MorphGoal goal = kind[0] == 'm' ? malformedGoal(k, half_second, expected) : roll % 2 ? one_second : two_seconds;
      const ros::WallTime sent = ros::WallTime::now();
      client.sendGoal(goal);
      // The first answer: accepted (ACTIVE) or refused. (A cancel sent before it can
      // leave actionlib's client-side goal LOST: a client waits for it first.)
      while (client.getState() == State::PENDING && (ros::WallTime::now() - sent).toSec() < 30.0)
        ros::WallDuration(0.001).sleep();
      const double answer = (ros::WallTime::now() - sent).toSec();
      if (kind[0] == 'c') {  // cancel at once (the goal may still wait) or after a few ms (running)
        if (roll % 2) ros::WallDuration(0.001 * (random() % 30)).sleep();
        client.cancelGoal();
      }
      const bool finished = client.waitForResult(ros::Duration(120.0));
      const State state = client.getState();
      const MorphResultConstPtr r = client.getResult();
      std::string fault;
      if (!finished) fault = "no result within 120 s";
      else if (kind[0] == 'g' && state != State::SUCCEEDED) fault = "a good goal ended " + state.toString();
      else if (kind[0] == 'm' && (state != State::REJECTED || !r || r->error_code != MorphResult::INVALID_GOAL ||
                                  r->message.rfind(expected, 0) != 0))
        fault = "a malformed goal ended " + state.toString() + " (" + (r ? r->message : "no result") + "), expected '" +
                expected + "...'";
      else if (kind[0] == 'c' && state != State::PREEMPTED && state != State::RECALLED && state != State::SUCCEEDED)
        fault = "a cancelled goal ended " + state.toString();
      else if (kind[0] == 'c' && state == State::PREEMPTED && (!r || r->error_code != MorphResult::PREEMPTED))
        fault = "a preempted goal's error_code is not PREEMPTED";
      std::lock_guard<std::mutex> lock(mutex);
      ++result.sent;
      result.good += kind[0] == 'g';
      result.malformed += kind[0] == 'm';
      result.cancels += kind[0] == 'c';
      result.succeeded += state == State::SUCCEEDED;
      result.rejected += state == State::REJECTED;
      result.preempted += state == State::PREEMPTED || state == State::RECALLED;
      result.longest_answer_s = std::max(result.longest_answer_s, answer);
      if (!fault.empty()) result.wrong.push_back("goal " + std::to_string(k) + " (" + kind + ", client " + std::to_string(id) + "): " + fault);
    }
    wait_for_end();
  };
  std::vector<std::thread> threads;
  for (int id = 0; id < settings.clients; ++id) threads.emplace_back(client_loop, id);
  {
    std::unique_lock<std::mutex> lock(end_mutex);
    end_changed.wait(lock, [&] { return clients_done == settings.clients; });
  }
  sample(false);
  {
    std::lock_guard<std::mutex> lock(end_mutex);
    end_taken = true;
  }
  end_changed.notify_all();
  for (std::thread& t : threads) t.join();
  result.seconds = (ros::WallTime::now() - start).toSec();
  return result;
}

inline void print(const Result& r, FILE* out = stdout) {
  std::fprintf(out,
               "soak: %d goals in %.1f s (%d good, %d malformed, %d cancelled): %d succeeded, %d rejected, %d preempted; "
               "%zu ended wrongly; longest answer %.3f s\n",
               r.sent, r.seconds, r.good, r.malformed, r.cancels, r.succeeded, r.rejected, r.preempted, r.wrong.size(),
               r.longest_answer_s);
  if (r.server_pid > 0)
    std::fprintf(out,
                 "soak: server pid %d: resident %.1f MB after warm-up, %.1f MB at the end (%+.2f MB; peak %.1f MB); "
                 "file descriptors %d -> %d; threads %d -> %d\n",
                 r.server_pid, r.warm.resident_mb, r.end.resident_mb, r.end.resident_mb - r.warm.resident_mb,
                 r.peak_resident_mb, r.warm.file_descriptors, r.end.file_descriptors, r.warm.threads, r.end.threads);
  for (const std::string& w : r.wrong) std::fprintf(out, "soak: wrong: %s\n", w.c_str());
}

}  // namespace soak
}  // namespace marionette_morph
