// Benchmark (not a test): the paper arm's waving morph, and the same motion repeated
// to 20, 40 and 80 s; wall time, iterations, cost and time per iteration split into its
// parts. Also the latency of a cancel request. Run: build/devel/lib/marionette_morph/bench_morph
#include <benchmark/benchmark.h>

#include <thread>

#include "marionette_morph/io/csv.hpp"
#include "marionette_morph/io/morph_job.hpp"

using namespace marionette_morph;

namespace {

/// The waving source repeated `times` times back to back (it starts and ends at rest).
SourceMotion repeated(int times) {
  const SourceMotion one = readSourceCsv(std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/waving-arm.csv");
  SourceMotion m;
  m.origin = one.origin + " x" + std::to_string(times);
  m.joints = one.joints;
  const int n = static_cast<int>(one.times.size());
  m.positions.resize((n - 1) * times + 1, one.joints.size());
  for (int r = 0; r < times; ++r)
    for (int k = (r == 0 ? 0 : 1); k < n; ++k) {
      m.positions.row(static_cast<int>(m.times.size())) = one.positions.row(k);
      m.times.push_back(r * one.duration() + one.times[k]);
    }
  return m;
}

void BM_WavingMorph(benchmark::State& state) {
  const MorphConfig config = loadMorphConfig("paper_arm");
  const SourceMotion motion = repeated(static_cast<int>(state.range(0)));
  const MorphProblem problem = buildMorphProblem(config, motion);
  const TrajectoryPair initial =
      constantTrajectory(problem.start_time, problem.end_time, problem.initial_state, Vector::Zero(2));
  SolverResult result;
  for (auto _ : state) {
    ProntoSolver solver(problem, config.options);
    result = solver.solve(initial);
    state.SetIterationTime(result.wall_time_s);
  }
  double regulator = 0, direction = 0, line_search = 0;
  for (const IterationReport& r : result.history) {
    regulator += r.regulator_s;
    direction += r.direction_s;
    line_search += r.line_search_s;
  }
  const double n = std::max<size_t>(1, result.history.size());
  state.counters["horizon_s"] = problem.end_time - problem.start_time;
  state.counters["iterations"] = result.iterations;
  state.counters["converged"] = result.converged();
  state.counters["cost"] = result.cost;
  state.counters["wall_s"] = result.wall_time_s;
  state.counters["regulator_s_per_it"] = regulator / n;
  state.counters["direction_s_per_it"] = direction / n;
  state.counters["line_search_s_per_it"] = line_search / n;
}
BENCHMARK(BM_WavingMorph)->Arg(1)->Arg(2)->Arg(4)->Arg(8)->UseManualTime()->Iterations(1)->Unit(benchmark::kSecond);

/// From setting the cancel flag to solve() returning (the 0.2 s target).
void BM_CancelLatency(benchmark::State& state) {
  const MorphConfig config = loadMorphConfig("paper_arm");
  const MorphProblem problem = buildMorphProblem(config, repeated(1));
  const TrajectoryPair initial =
      constantTrajectory(problem.start_time, problem.end_time, problem.initial_state, Vector::Zero(2));
  double worst = 0.0;
  for (auto _ : state) {
    std::atomic<bool> cancel{false};
    ProntoSolver solver(problem, config.options);
    std::chrono::steady_clock::time_point requested;
    std::thread canceller([&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(700));
      requested = std::chrono::steady_clock::now();
      cancel = true;
    });
    solver.solve(initial, nullptr, &cancel);
    const double latency = std::chrono::duration<double>(std::chrono::steady_clock::now() - requested).count();
    canceller.join();
    worst = std::max(worst, latency);
    state.SetIterationTime(latency);
  }
  state.counters["worst_latency_s"] = worst;
}
BENCHMARK(BM_CancelLatency)->UseManualTime()->Iterations(5)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
