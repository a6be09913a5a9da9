// scripts/morph: offline trajectory morphing, no ROS master needed.
//
//   morph --model paper_arm --source motion.csv --out result.csv --report report.json
//         [--config FILE] [--options FILE] [--plot DIR] [--animate FILE.gif] [--quiet]
#include <sys/stat.h>

#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <map>
#include <string>

#include "marionette_morph/core/allocator.hpp"
#include "marionette_morph/io/csv.hpp"
#include "marionette_morph/io/morph_job.hpp"
#include "marionette_morph/io/result_writer.hpp"

using namespace marionette_morph;

namespace {
const char* kUsage =
    "usage: morph --model NAME --source FILE.csv [--out result.csv] [--report report.json]\n"
    "             [--config FILE.yaml] [--options FILE.yaml] [--plot DIR] [--quiet]\n"
    "             [--animate FILE.gif|FILE.mp4]   (the marionette beside the source; .mp4 needs ffmpeg)\n"
    "             [--start S] [--duration S]   (a window of the source; FILE.bvh: motion capture)\n"
    "             [--keep-leading-pose]   (BVH: keep a calibration pose the file starts with)\n"
    "             [--initial-guess given|string_tracking]   (the first iterate; the options' by default)\n"
    "             [--max-horizon S] [--max-file-mb N] [--max-samples N] [--max-channels N]\n"
    "                 (limits on the source: 600 s, 1024 MB, 1000000 samples, 4096 channels)\n"
    "CSV: a header naming 'time' and the joints (radians), any order. Exit: 0 converged, 3 not converged\n"
    "(files written), 2 bad input, 1 internal error.\n"
    "examples:\n"
    "  morph --model paper_arm --source data/waving-arm.csv --out result.csv --report report.json --plot plots\n"
    "  morph --model puppet --source data/mocap/cmu-01_01.bvh --start 1 --duration 2 --animate puppet.gif\n";

struct Arguments {
  std::map<std::string, std::string> values;
  bool quiet = false;
  bool keep_leading_pose = false;
};

Arguments parse(int argc, char** argv) {
  Arguments a;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--quiet") { a.quiet = true; continue; }
    if (arg == "--keep-leading-pose") { a.keep_leading_pose = true; continue; }
    if (arg == "--help" || arg == "-h") { std::cout << kUsage; std::exit(0); }
    static const char* known[] = {"--model", "--source", "--out", "--report", "--config", "--options", "--plot",
                                  "--start", "--duration", "--initial-guess", "--animate"};
    bool ok = false;
    for (const char* k : known) ok |= arg == k;
    for (const char* k : kLimitOptions) ok |= arg == k;
    if (!ok) throw MorphError("unknown argument '" + arg + "'");
    if (i + 1 >= argc) throw MorphError("argument " + arg + " needs a value");
    a.values[arg.substr(2)] = argv[++i];
  }
  for (const char* required : {"model", "source"})
    if (!a.values.count(required)) throw MorphError(std::string("missing --") + required);
  return a;
}

std::string get(const Arguments& a, const std::string& key) {
  const auto it = a.values.find(key);
  return it == a.values.end() ? "" : it->second;
}
}  // namespace

int main(int argc, char** argv) {
  keepFreedMemoryForReuse();
  try {
    const Arguments args = parse(argc, argv);
    MorphConfig config = loadMorphConfig(get(args, "model"), get(args, "config"));
    if (!get(args, "options").empty()) config.options = loadSolverOptions(get(args, "options"), config.options);
    if (const std::string start = get(args, "initial-guess"); !start.empty()) {
      if (!isInitialGuess(start))
        throw MorphError("--initial-guess: '" + start + "' is not 'given' or 'string_tracking'");
      config.options.initial_guess = start;
    }
    const std::string config_path = get(args, "config").empty() ? defaultConfigPath(get(args, "model")) : get(args, "config");
    auto seconds = [&](const std::string& key) {
      const std::string text = get(args, key);
      if (text.empty()) return 0.0;
      char* end = nullptr;
      const double v = std::strtod(text.c_str(), &end);
      if (*end != '\0' || !(v >= 0)) throw MorphError("--" + key + ": '" + text + "' is not a time >= 0 (s)");
      return v;
    };
    SourceReadOptions read_options{seconds("start"), seconds("duration"), args.keep_leading_pose};
    applyLimitOptions(read_options, args.values);
    const SourceRecording recording = readSource(get(args, "source"), config_path, read_options);
    if (!args.quiet)
      for (const std::string& note : recording.notes) std::fprintf(stderr, "morph: note: %s\n", note.c_str());
    const SourceMotion& motion = recording.motion;
    const std::string out = get(args, "out"), report = get(args, "report"), plot = get(args, "plot");
    if (!out.empty()) checkWritable(out);
    if (!report.empty()) checkWritable(report);
    if (!plot.empty()) {
      ::mkdir(plot.c_str(), 0777);
      checkWritable(plot + "/result.csv");
    }
    const std::string animation = get(args, "animate");
    if (!animation.empty()) checkAnimationPath(animation);
    const MorphProblem problem = buildMorphProblem(config, motion);
    const Model& model = *problem.model;
    ProntoSolver solver(problem, config.options);
    const TrajectoryPair initial = constantTrajectory(problem.start_time, problem.end_time, problem.initial_state,
                                                      Vector::Zero(model.numInput()));
    IterationCallback progress;
    if (!args.quiet)
      progress = [](const IterationReport& r) {
        std::fprintf(stderr, "iter %2d  cost %.6g  Dh.zeta %.3e  %-8s  step %.4g  (%.3f s: lin %.3f reg %.3f dir %.3f ls %.3f)%s%s\n",
                     r.iteration, r.cost, r.descent, toString(r.method), r.step, r.elapsed_s, r.linearization_s,
                     r.regulator_s, r.direction_s, r.line_search_s, r.note.empty() ? "" : "  note: ", r.note.c_str());
      };
    SolverResult result = solver.solve(initial, progress);
    result.message += unsmoothedSourceHint(config, result);
    if (result.status == SolverStatus::kFailed && result.history.empty())
      throw MorphError("the morph failed: " + result.message);
    const SampledResult samples = sampleResult(problem, result.trajectory);
    if (!out.empty()) writeResultCsv(out, model, samples);
    if (!report.empty()) writeReportJson(report, model, motion.origin, result, samples);
    if (!plot.empty()) {
      writeReportJson(plot + "/report.json", model, motion.origin, result, samples);
      writePlots(plot, model, samples);
    }
    if (!animation.empty()) writeAnimation(animation, model, samples);
    if (!args.quiet && !result.initial_guess_failure.empty())
      std::fprintf(stderr, "morph: note: started from the given curve (the marionette held still): %s\n",
                   result.initial_guess_failure.c_str());
    if (!args.quiet)
      std::fprintf(stderr, "%s after %d iterations: cost %.6g, %.3f s, max loop residual %.2e m\n",
                   toString(result.status), result.iterations, result.cost, result.wall_time_s,
                   samples.max_loop_residual);
    if (!args.quiet && model.numStrings() > 0) std::fprintf(stderr, "%s\n", stringsSummary(model, samples).c_str());
    return result.converged() ? 0 : 3;
  } catch (const MorphError& e) {
    std::fprintf(stderr, "morph: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "morph: internal error: %s\n", e.what());
    return 1;
  }
}
