// morph_client: sends a source motion (CSV, or a rosbag of JointState or
// JointTrajectory messages) to the morph action server, prints the feedback, and
// writes the result (CSV like scripts/morph, a JSON summary, and a bag of the
// server's output topics that drives marionette_controller when played back).
//
//   morph_client --source FILE.csv|FILE.bvh|FILE.bag [--start S] [--duration S] [--topic T]
//                [--keep-leading-pose]
//                [--model paper_arm] [--map NAME]
//                [--max-iterations N] [--tolerance X] [--initial-guess given|string_tracking]
//                [--max-wall-time S]
//                [--action /morph_server/morph]
//                [--out result.csv] [--report report.json] [--bag result.bag]
//                [--plot DIR] [--wait-performance] [--timeout S] [--quiet]
//
// Exit status: 0 converged, 3 not converged (result written), 4 preempted, 2 bad
// input or rejected goal, 1 other failures (no server, timeout).
#include <actionlib/client/simple_action_client.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <ros/ros.h>

#include <sys/stat.h>

#include <csignal>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>

#include "marionette_morph/MorphAction.h"
#include "marionette_morph/PerformanceState.h"
#include "marionette_morph/io/csv.hpp"
#include "marionette_morph/io/result_writer.hpp"
#include "marionette_morph/ros/conversions.hpp"

using namespace marionette_morph;

namespace {
const char* kUsage =
    "usage: morph_client --source FILE.csv|FILE.bvh|FILE.bag [--start S] [--duration S] [--topic T]\n"
    "                    [--keep-leading-pose]\n"
    "                    [--model NAME] [--map NAME]\n"
    "                    [--max-iterations N] [--tolerance X] [--initial-guess given|string_tracking]\n"
    "                    [--max-wall-time S]   (the solve's time budget; 0: the server's)\n"
    "                    [--max-horizon S] [--max-file-mb N] [--max-samples N] [--max-channels N]\n"
    "                        (limits on a CSV or BVH source: 600 s, 1024 MB, 1000000 samples, 4096 channels)\n"
    "                    [--action NAME] [--out result.csv]\n"
    "                    [--report report.json] [--bag result.bag] [--plot DIR] [--wait-performance]\n"
    "                    [--animate FILE.gif|FILE.mp4]   (the marionette beside the source; .mp4 needs ffmpeg)\n"
    "                    [--controller-state TOPIC] [--timeout S] [--quiet]\n"
    "CSV: a header naming 'time' and the joints (radians), any order. Exit: 0 succeeded, 3 not converged\n"
    "(files written), 4 preempted, 2 bad input or goal rejected, 1 no server, server lost or timeout.\n"
    "examples (with roslaunch marionette_morph morph.launch running):\n"
    "  morph_client --source data/waving-arm.csv --out result.csv --report report.json --wait-performance\n"
    "  morph_client --model puppet --source data/mocap/cmu-01_01.bvh --start 1 --duration 2 --animate puppet.gif\n";

/// s without a connection to the server, a goal outstanding, before the client gives up.
constexpr double kServerLostSeconds = 3.0;

volatile std::sig_atomic_t interrupted = 0;
void onSignal(int) { interrupted = 1; }

struct Arguments {
  std::map<std::string, std::string> values{{"model", "paper_arm"},
                                            {"action", "/morph_server/morph"},
                                            {"controller-state", "/marionette_controller/state"},
                                            {"timeout", "600"}};
  bool quiet = false, wait_performance = false, keep_leading_pose = false;
  std::string get(const std::string& key) const {
    const auto it = values.find(key);
    return it == values.end() ? "" : it->second;
  }
};

Arguments parse(int argc, char** argv) {
  Arguments a;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg.rfind("__", 0) == 0 || arg.find(":=") != std::string::npos) continue;  // ROS remappings
    if (arg == "--quiet") { a.quiet = true; continue; }
    if (arg == "--wait-performance") { a.wait_performance = true; continue; }
    if (arg == "--keep-leading-pose") { a.keep_leading_pose = true; continue; }
    if (arg == "--help" || arg == "-h") { std::fputs(kUsage, stdout); std::exit(0); }
    static const char* known[] = {"--source", "--topic", "--model", "--map", "--max-iterations", "--tolerance", "--initial-guess", "--max-wall-time",
                                  "--action", "--out", "--report", "--bag", "--plot", "--controller-state", "--timeout",
                                  "--start", "--duration", "--animate"};
    bool ok = false;
    for (const char* k : known) ok |= arg == k;
    for (const char* k : kLimitOptions) ok |= arg == k;
    if (!ok) throw MorphError("unknown argument '" + arg + "'\n" + kUsage);
    if (i + 1 >= argc) throw MorphError("argument " + arg + " needs a value");
    a.values[arg.substr(2)] = argv[++i];
  }
  if (a.get("source").empty()) throw MorphError(std::string("missing --source\n") + kUsage);
  return a;
}

double number(const Arguments& a, const std::string& key) {
  const std::string text = a.get(key);
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0') throw MorphError("--" + key + ": '" + text + "' is not a number");
  return v;
}

bool endsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

/// The source motion in a bag: JointState messages (timed by header stamps, or by
/// their bag times if stamps are zero) or the last JointTrajectory message.
SourceMotion readSourceBag(const std::string& path, std::string topic) {
  rosbag::Bag bag;
  try {
    bag.open(path, rosbag::bagmode::Read);
  } catch (const rosbag::BagException& e) {
    throw MorphError(path + ": cannot read the bag: " + e.what());
  }
  if (topic.empty()) {
    rosbag::View all(bag);
    std::vector<std::string> candidates;
    for (const rosbag::ConnectionInfo* c : all.getConnections())
      if ((c->datatype == "sensor_msgs/JointState" || c->datatype == "trajectory_msgs/JointTrajectory") &&
          std::find(candidates.begin(), candidates.end(), c->topic) == candidates.end())
        candidates.push_back(c->topic);
    if (candidates.empty()) throw MorphError(path + ": no sensor_msgs/JointState or trajectory_msgs/JointTrajectory topic");
    if (candidates.size() > 1) {
      std::string list;
      for (const std::string& t : candidates) list += " " + t;
      throw MorphError(path + ": several source topics, choose one with --topic:" + list);
    }
    topic = candidates.front();
  }
  rosbag::View view(bag, rosbag::TopicQuery(topic));
  if (view.size() == 0) throw MorphError(path + ": no messages on topic " + topic);
  const std::string where = path + ":" + topic;
  std::vector<sensor_msgs::JointState> states;
  std::vector<double> stamps, bag_times;
  trajectory_msgs::JointTrajectory::ConstPtr trajectory;
  for (const rosbag::MessageInstance& m : view) {
    if (auto js = m.instantiate<sensor_msgs::JointState>()) {
      states.push_back(*js);
      stamps.push_back(js->header.stamp.toSec());
      bag_times.push_back(m.getTime().toSec());
    } else if (auto jt = m.instantiate<trajectory_msgs::JointTrajectory>()) {
      trajectory = jt;
    } else {
      throw MorphError(where + ": messages of type " + m.getDataType() + " are not a source motion");
    }
  }
  if (trajectory && !states.empty()) throw MorphError(where + ": mixes JointState and JointTrajectory messages");
  if (trajectory) return readSourceMotionMsg(*trajectory, where);
  const bool stamped = std::all_of(stamps.begin(), stamps.end(), [](double t) { return t > 0; });
  return readJointStateMsgs(states, stamped ? stamps : bag_times, where);
}

void writeSummaryJson(const std::string& path, const MorphGoal& goal, const std::string& source, const std::string& state,
                      const MorphResult& r, const std::vector<MorphFeedback>& feedback) {
  std::ostringstream j;
  j << "{\n  \"model\": " << jsonString(goal.model) << ",\n  \"source\": " << jsonString(source)
    << ",\n  \"status\": " << jsonString(state) << ",\n  \"message\": " << jsonString(r.message) << ",\n"
    << "  \"error_code\": " << r.error_code << ",\n  \"iterations\": " << r.iterations << ",\n"
    << "  \"converged\": " << (r.converged ? "true" : "false") << ",\n  \"final_cost\": " << jsonNumber(r.final_cost)
    << ",\n  \"strings_mode\": " << jsonString(r.strings_mode) << ",\n  \"objective\": " << jsonNumber(r.objective)
    << ",\n  \"constraint_cost\": " << jsonNumber(r.constraint_cost) << ",\n  \"initial_guess\": " << jsonString(r.initial_guess)
    << ",\n  \"wall_time_s\": " << jsonNumber(r.wall_time) << ",\n  \"max_loop_residual_m\": " << jsonNumber(r.max_loop_residual)
    << ",\n  \"samples\": " << r.trajectory.points.size() << ",\n  \"history\": [";
  for (size_t i = 0; i < feedback.size(); ++i) {
    const MorphFeedback& f = feedback[i];
    j << (i ? ",\n" : "\n") << "    {\"iteration\": " << f.iteration << ", \"cost\": " << jsonNumber(f.cost)
      << ", \"descent\": " << jsonNumber(f.descent) << ", \"method\": " << jsonString(f.method) << ", \"step\": " << jsonNumber(f.step)
      << ", \"elapsed_s\": " << jsonNumber(f.elapsed) << "}";
  }
  j << "\n  ]\n}\n";
  writeFileAtomically(path, j.str());
}

/// The connection header `rosbag record` stores for a latched publisher of M: with it
/// `rosbag play` publishes the message latched, as the server does.
template <class M>
boost::shared_ptr<ros::M_string> latchedConnectionHeader(const M& message) {
  auto header = boost::make_shared<ros::M_string>();
  (*header)["type"] = ros::message_traits::datatype(message);
  (*header)["md5sum"] = ros::message_traits::md5sum(message);
  (*header)["message_definition"] = ros::message_traits::definition(message);
  (*header)["callerid"] = ros::this_node::getName();
  (*header)["latching"] = "1";
  return header;
}

/// A bag of the server's output topics (latched on the server, and in the bag) at the
/// result's stamp.
void writeResultBag(const std::string& path, const std::string& prefix, const MorphResult& r) {
  const std::string tmp = path + ".partial";
  {
    rosbag::Bag bag(tmp, rosbag::bagmode::Write);
    const ros::Time t = r.trajectory.header.stamp.isZero() ? ros::TIME_MIN : r.trajectory.header.stamp;
    bag.write(prefix + "admissible_trajectory", t, r.trajectory, latchedConnectionHeader(r.trajectory));
    bag.write(prefix + "string_setpoints", t, r.strings, latchedConnectionHeader(r.strings));
    bag.write(prefix + "source_skeleton", t, r.source_skeleton, latchedConnectionHeader(r.source_skeleton));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) throw MorphError(path + ": cannot write the bag");
}
}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "morph_client", ros::init_options::AnonymousName | ros::init_options::NoSigintHandler);
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  try {
    const Arguments args = parse(argc, argv);
    const std::string source = args.get("source"), out = args.get("out"), report = args.get("report"),
                      bag_out = args.get("bag"), plot = args.get("plot");
    if (!plot.empty()) ::mkdir(plot.c_str(), 0777);
    for (const std::string& path : {out, report, bag_out, plot.empty() ? plot : plot + "/result.csv"})
      if (!path.empty()) checkWritable(path);
    const std::string animation = args.get("animate");
    if (!animation.empty()) checkAnimationPath(animation);
    MorphGoal goal;
    goal.model = args.get("model");
    goal.map = args.get("map");
    if (!args.get("max-iterations").empty()) goal.max_iterations = static_cast<int>(number(args, "max-iterations"));
    if (!args.get("tolerance").empty()) goal.tolerance = number(args, "tolerance");
    if (!args.get("max-wall-time").empty()) goal.max_wall_time = number(args, "max-wall-time");
    goal.initial_guess = args.get("initial-guess");
    const double start = args.get("start").empty() ? 0.0 : number(args, "start");
    const double duration = args.get("duration").empty() ? 0.0 : number(args, "duration");
    // CSV, or BVH motion capture through the model's bvh_map (config/<model>.yaml).
    SourceRecording recording;
    if (endsWith(source, ".bag")) recording.motion = readSourceBag(source, args.get("topic"));
    else {
      SourceReadOptions read_options{start, duration, args.keep_leading_pose};
      applyLimitOptions(read_options, args.values);
      recording = readSource(source, defaultConfigPath(goal.model), read_options);
    }
    if (!args.quiet)
      for (const std::string& note : recording.notes) std::fprintf(stderr, "morph_client: note: %s\n", note.c_str());
    const SourceMotion& motion = recording.motion;
    goal.source = createSourceTrajectoryMsg(motion);
    // A motion-capture actor is drawn beside the marionette (no frames: nothing sent).
    goal.source_skeleton = createSkeletonTrajectoryMsg(recording.skeleton, ros::Time(), "");
    const double timeout = number(args, "timeout");

    const std::string action = args.get("action");
    actionlib::SimpleActionClient<MorphAction> client(action, true);
    if (!client.waitForServer(ros::Duration(std::min(timeout, 60.0))))
      throw std::runtime_error("no morph server at " + action + " (is morph_server running?)");
    // The controller's state, written by the spinner's thread, read by this one.
    std::mutex state_mutex;
    uint32_t completed_before = 0;
    bool have_state = false;
    PerformanceState last_state;
    ros::NodeHandle nh;
    ros::Subscriber state_sub;
    if (args.wait_performance)
      state_sub = nh.subscribe<PerformanceState>(args.get("controller-state"), 10, [&](const PerformanceState::ConstPtr& s) {
        std::lock_guard<std::mutex> lock(state_mutex);
        if (!have_state) completed_before = s->completed;
        have_state = true;
        last_state = *s;
      });
    ros::AsyncSpinner spinner(1);
    spinner.start();

    std::vector<MorphFeedback> feedback;
    std::mutex feedback_mutex;
    const bool quiet = args.quiet;
    if (!quiet)
      std::fprintf(stderr, "morph_client: sending %zu samples (%.3f s) of %s to %s\n", motion.times.size(),
                   motion.duration(), source.c_str(), action.c_str());
    client.sendGoal(goal, {}, {}, [&](const MorphFeedback::ConstPtr& f) {
      if (f->state == "queued") {  // waiting for the server's worker: not an iteration
        if (!quiet) std::fprintf(stderr, "queued: place %d\n", f->queue_position);
        return;
      }
      std::lock_guard<std::mutex> lock(feedback_mutex);
      feedback.push_back(*f);
      if (!quiet)
        std::fprintf(stderr, "iter %2d  cost %.6g  Dh.zeta %.3e  %-8s  step %.4g  (%.3f s)\n", f->iteration, f->cost,
                     f->descent, f->method.c_str(), f->step, f->elapsed);
    });
    const ros::WallTime deadline = ros::WallTime::now() + ros::WallDuration(timeout);
    bool cancelled = false;
    ros::WallTime connected = ros::WallTime::now();  // when the server was last seen connected
    while (!client.getState().isDone()) {
      // A server that dies (or whose host drops off) leaves the goal active forever:
      // reported once its connections have been gone for kServerLostSeconds.
      if (client.isServerConnected()) connected = ros::WallTime::now();
      else if ((ros::WallTime::now() - connected).toSec() > kServerLostSeconds)
        throw std::runtime_error("the server at " + action + " went away while the goal was " +
                                 client.getState().toString() + " (no connection for " +
                                 std::to_string(static_cast<int>(kServerLostSeconds)) + " s)");
      if (interrupted && !cancelled) {
        std::fprintf(stderr, "morph_client: cancelling the goal\n");
        client.cancelGoal();
        cancelled = true;
      }
      if (ros::WallTime::now() > deadline) {
        client.cancelGoal();
        throw std::runtime_error("no result within --timeout " + args.get("timeout") + " s");
      }
      ros::WallDuration(0.01).sleep();
    }
    const actionlib::SimpleClientGoalState state = client.getState();
    const MorphResult::ConstPtr result = client.getResult();
    if (!result) throw std::runtime_error("the server sent no result (" + state.toString() + ")");
    if (!quiet) std::fprintf(stderr, "morph_client: %s: %s\n", state.toString().c_str(), result->message.c_str());
    if (state == actionlib::SimpleClientGoalState::REJECTED) return 2;
    if (!result->trajectory.points.empty()) {
      const std::shared_ptr<const Model> model = makeModel(goal.model);
      const SampledResult samples = readResultMsg(*model, *result);
      if (!out.empty()) writeResultCsv(out, *model, samples);
      const bool has_desired = samples.desired_states.rows() == static_cast<long>(samples.times.size());
      if ((!plot.empty() || !animation.empty()) && !has_desired)
        throw MorphError("result.desired: missing, nothing to draw the marionette against");
      if (!plot.empty()) {
        {
          std::lock_guard<std::mutex> lock(feedback_mutex);
          writeSummaryJson(plot + "/report.json", goal, source, state.toString(), *result, feedback);
        }
        writePlots(plot, *model, samples);
        if (!quiet) std::fprintf(stderr, "morph_client: plots in %s\n", plot.c_str());
      }
      if (!animation.empty()) {
        writeAnimation(animation, *model, samples);
        if (!quiet) std::fprintf(stderr, "morph_client: animation in %s\n", animation.c_str());
      }
      if (!bag_out.empty()) {
        const std::string ns = action.substr(0, action.find_last_of('/') + 1);
        writeResultBag(bag_out, ns, *result);
      }
    }
    {
      std::lock_guard<std::mutex> lock(feedback_mutex);
      if (!report.empty()) writeSummaryJson(report, goal, source, state.toString(), *result, feedback);
    }
    if (state == actionlib::SimpleClientGoalState::PREEMPTED) return 4;
    if (state != actionlib::SimpleClientGoalState::SUCCEEDED) return 3;
    if (args.wait_performance) {
      if (!quiet) std::fprintf(stderr, "morph_client: waiting for the performance on %s\n", args.get("controller-state").c_str());
      for (;;) {
        if (interrupted) return 1;
        if (ros::WallTime::now() > deadline) throw std::runtime_error("the performance did not finish within --timeout");
        {
          // One full pass played (finished, or a lap when the controller loops).
          std::lock_guard<std::mutex> lock(state_mutex);
          if (have_state && last_state.completed > completed_before &&
              std::abs(last_state.duration - result->trajectory.points.back().time_from_start.toSec()) < 1e-6)
            break;
        }
        ros::WallDuration(0.02).sleep();
      }
      std::lock_guard<std::mutex> lock(state_mutex);
      if (!quiet) std::fprintf(stderr, "morph_client: the performance has played (%.3f s)\n", last_state.duration);
    }
    return 0;
  } catch (const MorphError& e) {
    std::fprintf(stderr, "morph_client: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "morph_client: %s\n", e.what());
    return 1;
  }
}
