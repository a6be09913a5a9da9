// Benchmark (not a test): the model algorithms the integrators call at every step, per
// call, for the paper arm and the puppet: f(x, u), its Jacobians, the Newton terms and
// the projection onto the constraint manifold, at a state near the rest pose.
// Run: build/devel/lib/marionette_morph/bench_model [--benchmark_filter=REGEX]
#include <benchmark/benchmark.h>

#include <random>

#include "marionette_morph/core/model.hpp"
#include "marionette_morph/core/paper_arm.hpp"
#include "marionette_morph/io/model_file.hpp"

using namespace marionette_morph;

namespace {

const Model& modelOf(int which) {
  static const Model arm(paperArmDescription());
  static const Model puppet(loadModelDescription(modelFilePath("puppet")));
  return which == 0 ? arm : puppet;
}

/// The rest state with small joint offsets and velocities, moved onto the manifold.
Vector testState(const Model& model) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> d(-1.0, 1.0);
  Vector x = model.restState();
  const int nq = model.numConfiguration();
  for (int i = 0; i < model.numDynamic(); ++i) x[i] += 0.05 * d(rng);
  for (int i = nq; i < x.size(); ++i) x[i] = 0.2 * d(rng);
  projectOntoConstraints(model, x);
  return x;
}

/// Times `call(model, data, x, u)` at the test state of model state.range(0).
template <class Call>
void timeModelCall(benchmark::State& state, Call call) {
  const Model& model = modelOf(static_cast<int>(state.range(0)));
  ModelData data(model);
  const Vector x = testState(model), u = Vector::Constant(model.numInput(), 0.1);
  for (auto _ : state) {
    call(model, data, x, u);
    benchmark::ClobberMemory();
  }
  state.SetLabel(state.range(0) == 0 ? "paper_arm" : "puppet");
}

void BM_Dynamics(benchmark::State& state) { timeModelCall(state, computeDynamics); }
BENCHMARK(BM_Dynamics)->Arg(0)->Arg(1);

void BM_DynamicsDerivatives(benchmark::State& state) { timeModelCall(state, computeDynamicsDerivatives); }
BENCHMARK(BM_DynamicsDerivatives)->Arg(0)->Arg(1);

void BM_DynamicsSecondDerivatives(benchmark::State& state) {
  const Vector costate = Vector::Constant(modelOf(static_cast<int>(state.range(0))).numState(), 0.3);
  timeModelCall(state, [&](const Model& model, ModelData& data, const Vector& x, const Vector& u) {
    computeDynamicsSecondDerivatives(model, data, x, u, costate);
  });
}
BENCHMARK(BM_DynamicsSecondDerivatives)->Arg(0)->Arg(1);

/// A state already on the manifold (the common case inside an integration), and one
/// moved off it by 1e-6 (a step's drift).
void BM_ProjectOntoConstraints(benchmark::State& state) {
  const Model& model = modelOf(static_cast<int>(state.range(0)));
  Vector on = testState(model), x;
  Vector off = on;
  off.head(model.numDynamic()).array() += 1e-6;
  const Vector& start = state.range(1) == 0 ? on : off;
  for (auto _ : state) {
    x = start;
    benchmark::DoNotOptimize(projectOntoConstraints(model, x));
  }
  state.SetLabel(std::string(state.range(0) == 0 ? "paper_arm" : "puppet") + (state.range(1) == 0 ? ", on" : ", off"));
}
BENCHMARK(BM_ProjectOntoConstraints)->Args({0, 0})->Args({0, 1})->Args({1, 0})->Args({1, 1});

}  // namespace

BENCHMARK_MAIN();
