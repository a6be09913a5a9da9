// Benchmark (not a test): the paper arm's waving morph, and the same motion repeated
// to 20, 40 and 80 s; the puppet from motion capture; wall time, iterations, cost and
// time per iteration split into its parts. Also the latency of a cancel request.
// Run: build/devel/lib/marionette_morph/bench_morph [--benchmark_filter=REGEX]
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <thread>

#include "marionette_morph/core/allocator.hpp"
#include "marionette_morph/core/model.hpp"
#include "marionette_morph/core/paper_arm.hpp"
#include "marionette_morph/io/csv.hpp"
#include "marionette_morph/io/morph_job.hpp"

using namespace marionette_morph;

namespace {

/// The waving source repeated `times` times back to back (it starts and ends at rest).
SourceMotion repeated(int times) {
  return repeatedMotion(readSourceCsv(std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/waving-arm.csv"), times);
}

/// The time (s) of a fixed reference computation on this thread, the same for every
/// benchmark: 20000 evaluations of the paper arm's f(x, u) and its Jacobians (the kind
/// of scalar code a morph spends its time in) near its rest state, the fastest of three.
/// This VM's speed changes by up to 2.5x within an hour for the same binary (the same
/// instruction count); a morph's time divided by this, measured beside it, is a figure
/// of the build more than of the moment.
double referenceSeconds() {
  static const Model arm(paperArmDescription());
  ModelData data(arm);
  const Vector u = Vector::Constant(arm.numInput(), 0.1);
  double best = 1e300;
  for (int repeat = 0; repeat < 3; ++repeat) {
    Vector x = arm.restState();
    const auto start = std::chrono::steady_clock::now();
    for (int k = 0; k < 20000; ++k) {
      computeDynamicsDerivatives(arm, data, x, u);
      x[arm.numConfiguration()] = 1e-3 * (k % 7);  // a changing velocity, so nothing is hoisted
      benchmark::DoNotOptimize(data.A.data());
    }
    best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
  return best;
}

/// Solves the morph of `motion` once per benchmark iteration (the optimizer's own wall
/// time) and reports iterations, cost and the time per iteration split into its parts.
void runMorph(benchmark::State& state, const MorphConfig& config, const SourceMotion& motion) {
  const MorphProblem problem = buildMorphProblem(config, motion);
  const TrajectoryPair initial = constantTrajectory(problem.start_time, problem.end_time, problem.initial_state,
                                                    Vector::Zero(problem.model->numInput()));
  SolverResult result;
  double fastest_s = 1e300, reference_s = 1e300;
  for (auto _ : state) {
    ProntoSolver solver(problem, config.options);
    result = solver.solve(initial);
    state.SetIterationTime(result.wall_time_s);
    fastest_s = std::min(fastest_s, result.wall_time_s);
    reference_s = std::min(reference_s, referenceSeconds());  // outside the manual time
  }
  double linearization = 0, regulator = 0, direction = 0, line_search = 0;
  for (const IterationReport& r : result.history) {
    linearization += r.linearization_s;
    regulator += r.regulator_s;
    direction += r.direction_s;
    line_search += r.line_search_s;
  }
  const double n = std::max<size_t>(1, result.history.size());
  state.counters["horizon_s"] = problem.end_time - problem.start_time;
  state.counters["iterations"] = result.iterations;
  state.counters["converged"] = result.converged();
  state.counters["cost"] = result.cost;
  state.counters["barrier_phases"] = result.barrier_phases;
  state.counters["least_tension_n"] = sampleResult(problem, result.trajectory).least_tension.minCoeff();
  state.counters["wall_s"] = result.wall_time_s;
  state.counters["threads"] = config.options.threads;
  // The fastest run, the fastest reference computation after a run (see
  // referenceSeconds), and their ratio: both minima, so a transient stall of the VM in
  // one run or one reference does not count.
  state.counters["fastest_wall_s"] = fastest_s;
  state.counters["reference_s"] = reference_s;
  state.counters["fastest_in_references"] = fastest_s / reference_s;
  state.counters["linearization_s_per_it"] = linearization / n;  // A(t), B(t) tables
  state.counters["regulator_s_per_it"] = regulator / n;      // regulator Riccati (+ steepest direction beside it)
  state.counters["direction_s_per_it"] = direction / n;      // costate, Newton terms, descent Riccati
  state.counters["line_search_s_per_it"] = line_search / n;  // projections of the Armijo trials
}

void BM_WavingMorph(benchmark::State& state) {
  runMorph(state, loadMorphConfig("paper_arm"), repeated(static_cast<int>(state.range(0))));
}
BENCHMARK(BM_WavingMorph)->Arg(1)->Arg(2)->Arg(4)->Arg(8)->UseManualTime()->Iterations(1)->Unit(benchmark::kSecond);

/// The 10 s waving morph on one core (threads: 1), as the first issue's target asks.
void BM_WavingMorphOneCore(benchmark::State& state) {
  MorphConfig config = loadMorphConfig("paper_arm");
  config.options.threads = 1;
  runMorph(state, config, repeated(1));
}
BENCHMARK(BM_WavingMorphOneCore)->UseManualTime()->Iterations(3)->Unit(benchmark::kSecond);

/// The same from the string-tracking start (SolverOptions::initial_guess): not the
/// benchmark problem, which pins the rest start, but the option a user may choose.
void BM_WavingMorphStringTrackingOneCore(benchmark::State& state) {
  MorphConfig config = loadMorphConfig("paper_arm");
  config.options.threads = 1;
  config.options.initial_guess = "string_tracking";
  runMorph(state, config, repeated(1));
}
BENCHMARK(BM_WavingMorphStringTrackingOneCore)->UseManualTime()->Iterations(3)->Unit(benchmark::kSecond);

/// Taut strings (the default) where the bilateral optimum pushes: data/arm-fast-drop.csv,
/// the arm raised by 1.2 rad over 0.5-1.5 s and let down in 0.25 s from 2 s (4 s in
/// all), faster than it falls. Arg 0: `strings: bilateral`, 1: taut.
void BM_ArmFastDrop(benchmark::State& state) {
  MorphConfig config = loadMorphConfig("paper_arm");
  config.options.threads = 1;
  config.taut_strings = state.range(0) == 1;
  state.SetLabel(config.taut_strings ? "taut" : "bilateral");
  runMorph(state, config, readSourceCsv(std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/arm-fast-drop.csv"));
}
BENCHMARK(BM_ArmFastDrop)->Arg(0)->Arg(1)->UseManualTime()->Iterations(1)->Unit(benchmark::kSecond);

/// The 10 s waving morph with the rig's reach on the control point, string_x in
/// [-0.5, 0.8] m (the unlimited optimum goes past 1.9 m).
void BM_WavingRigLimitedOneCore(benchmark::State& state) {
  MorphConfig config = loadMorphConfig("paper_arm");
  ModelDescription d = config.model->description();
  d.rig_limits.push_back({"string_x", -0.5, 0.8});
  config.model = std::make_shared<const Model>(d);
  config.options.threads = 1;
  config.options.max_iterations = 100;
  runMorph(state, config, repeated(1));
}
BENCHMARK(BM_WavingRigLimitedOneCore)->UseManualTime()->Iterations(1)->Unit(benchmark::kSecond);

/// The puppet (80 states, 18 inputs) morphed from the start of a shipped CMU recording
/// (its calibration pose dropped): BM_PuppetMorph2s/0 (cmu-01_01.bvh) and /1
/// (cmu-05_12.bvh), the first 2 s (the puppet's entrance from rest: config/puppet.yaml's lead_in).
/// The benchmark problems themselves, the first 10 s of each, are BM_PuppetMorph10s/0
/// and /1, registered when MORPH_BENCH_PUPPET_10S=1 is set: they run long.
void puppetMorph(benchmark::State& state, const std::string& file, double start, double duration) {
  runMorph(state, loadMorphConfig("puppet"),
           readSourceMotion(std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/mocap/" + file,
                            defaultConfigPath("puppet"), {start, duration}));
}

const char* recording(const benchmark::State& state) { return state.range(0) == 0 ? "cmu-01_01.bvh" : "cmu-05_12.bvh"; }

void BM_PuppetMorph2s(benchmark::State& state) {
  state.SetLabel(recording(state));
  puppetMorph(state, recording(state), 0.0, 2.0);
}
BENCHMARK(BM_PuppetMorph2s)->Arg(0)->Arg(1)->UseManualTime()->Iterations(1)->Unit(benchmark::kSecond);

void BM_PuppetMorph10s(benchmark::State& state) {
  state.SetLabel(recording(state));
  puppetMorph(state, recording(state), 0.0, 10.0);
}
const bool kFullPuppet = [] {
  if (const char* v = std::getenv("MORPH_BENCH_PUPPET_10S"); v && std::string(v) == "1")
    benchmark::RegisterBenchmark("BM_PuppetMorph10s", BM_PuppetMorph10s)
        ->Arg(0)->Arg(1)->UseManualTime()->Iterations(1)->Unit(benchmark::kSecond);
  return true;
}();

/// From setting the cancel flag to solve() returning (the 0.2 s target), the flag set at
/// 10 %, 25 %, ..., 70 % of an uncancelled run's time into the 10 s arm morph
/// (mid-optimization; a fixed 0.3 to 0.7 s once fell after the morph had finished, and
/// measured nothing). A run that does not end cancelled stops the benchmark with an
/// error: it measured nothing.
void BM_CancelLatency(benchmark::State& state) {
  const MorphConfig config = loadMorphConfig("paper_arm");
  const MorphProblem problem = buildMorphProblem(config, repeated(1));
  const TrajectoryPair initial =
      constantTrajectory(problem.start_time, problem.end_time, problem.initial_state, Vector::Zero(2));
  const double uncancelled_s = ProntoSolver(problem, config.options).solve(initial).wall_time_s;
  double worst = 0.0;
  for (auto _ : state) {
    std::atomic<bool> cancel{false};
    ProntoSolver solver(problem, config.options);
    const double at_s = uncancelled_s * (0.1 + 0.15 * static_cast<double>(state.iterations()));
    std::chrono::steady_clock::time_point requested;
    std::thread canceller([&] {
      std::this_thread::sleep_for(std::chrono::duration<double>(at_s));
      requested = std::chrono::steady_clock::now();
      cancel = true;
    });
    const SolverResult result = solver.solve(initial, nullptr, &cancel);
    const auto returned = std::chrono::steady_clock::now();
    canceller.join();
    const double latency = std::chrono::duration<double>(returned - requested).count();
    if (result.status != SolverStatus::kCancelled) {
      state.SkipWithError("the morph ended before the cancel took effect: nothing measured");
      break;
    }
    worst = std::max(worst, latency);
    state.SetIterationTime(latency);
  }
  state.counters["worst_latency_s"] = worst;
}
BENCHMARK(BM_CancelLatency)->UseManualTime()->Iterations(5)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  marionette_morph::keepFreedMemoryForReuse();  // as the morph CLI and server do
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
