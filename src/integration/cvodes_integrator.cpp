#include <arkode/arkode_erkstep.h>
#include <cvodes/cvodes.h>
#include <cvodes/cvodes_proj.h>
#include <nvector/nvector_serial.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <Eigen/LU>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "marionette_morph/integration/ode.hpp"
#include "marionette_morph/core/small_lu.hpp"

namespace marionette_morph {

struct CvodesIntegrator::Impl {
  SUNContext context = nullptr;
  OdeSystem* system = nullptr;
  Vector y, ydot, quad;
  double blow_up_bound = 1e8;
  double relative_tolerance = 1e-6, absolute_tolerance = 1e-10;
  Vector projected;  // the projection callback's workspace
  std::string last_error;    // from our callbacks: the root cause
  std::string solver_error;  // from CVODES' error handler
  long rhs_evaluations = 0;
  /// The quadratures are state components n .. n + nq (OdeSystem::quadratureWithRhs);
  /// y, ydot and quad keep the system's own sizes.
  bool fused = false;
};

namespace {
using Impl = CvodesIntegrator::Impl;

Eigen::Map<Vector> view(N_Vector v) { return Eigen::Map<Vector>(N_VGetArrayPointer(v), N_VGetLength(v)); }

// CVODES spends much of its time in vector sums and norms on short vectors (the
// predictor alone does q(q+1)/2 sums per step); the serial library's versions are
// scalar loops behind several special-case branches. These are the same operations
// as plain loops the compiler vectorizes (z may alias x or y, but element i is read
// before it is written, so the aliasing is harmless: `ivdep`); Eigen's unaligned-map
// expressions cost about 95 instructions a call on these 8- to 44-element vectors.
using VectorMap = Eigen::Map<Vector>;
VectorMap data(N_Vector v) { return VectorMap(NV_DATA_S(v), NV_LENGTH_S(v)); }
void linearSum(realtype a, N_Vector x, realtype b, N_Vector y, N_Vector z) {
  const long n = NV_LENGTH_S(z);
  const double* xd = NV_DATA_S(x);
  const double* yd = NV_DATA_S(y);
  double* zd = NV_DATA_S(z);
#pragma GCC ivdep
  for (long i = 0; i < n; ++i) zd[i] = a * xd[i] + b * yd[i];
}
void scale(realtype c, N_Vector x, N_Vector z) {
  const long n = NV_LENGTH_S(z);
  const double* xd = NV_DATA_S(x);
  double* zd = NV_DATA_S(z);
#pragma GCC ivdep
  for (long i = 0; i < n; ++i) zd[i] = c * xd[i];
}
void constant(realtype c, N_Vector z) {
  const long n = NV_LENGTH_S(z);
  double* zd = NV_DATA_S(z);
  for (long i = 0; i < n; ++i) zd[i] = c;
}
realtype wrmsNorm(N_Vector x, N_Vector w) {
  return std::sqrt(data(x).cwiseProduct(data(w)).squaredNorm() / static_cast<double>(NV_LENGTH_S(x)));
}
Vector linearCombinationOf(int count, const realtype* c, N_Vector* x) {
  Vector sum = c[0] * data(x[0]);
  for (int i = 1; i < count; ++i) sum += c[i] * data(x[i]);
  return sum;
}
int linearCombination(int count, realtype* c, N_Vector* x, N_Vector z) {
  if (count == 1) {
    scale(c[0], x[0], z);
    return 0;
  }
  if (count == 2) {
    linearSum(c[0], x[0], c[1], x[1], z);
    return 0;
  }
  for (int i = 1; i < count; ++i)
    if (x[i] == z) {  // not CVODES' use (z may be x[0]), but allowed by the interface
      const Vector sum = linearCombinationOf(count, c, x);
      data(z) = sum;
      return 0;
    }
  const long n = NV_LENGTH_S(z);
  double* zd = NV_DATA_S(z);
  const double* x0 = NV_DATA_S(x[0]);
  const double c0 = c[0];
#pragma GCC ivdep
  for (long j = 0; j < n; ++j) zd[j] = c0 * x0[j];
  for (int i = 1; i < count; ++i) {
    const double* xi = NV_DATA_S(x[i]);
    const double ci = c[i];
#pragma GCC ivdep
    for (long j = 0; j < n; ++j) zd[j] += ci * xi[j];
  }
  return 0;
}
int scaleAddMulti(int count, realtype* a, N_Vector x, N_Vector* y, N_Vector* z) {
  for (int i = 0; i < count; ++i) linearSum(a[i], x, 1.0, y[i], z[i]);
  return 0;
}
void useFastOperations(N_Vector v) {
  v->ops->nvlinearcombination = linearCombination;
  v->ops->nvscaleaddmulti = scaleAddMulti;
  v->ops->nvlinearsum = linearSum;
  v->ops->nvscale = scale;
  v->ops->nvconst = constant;
  v->ops->nvwrmsnorm = wrmsNorm;
}
// The dense matrix operations of the Newton matrix M = I - gamma J.
Eigen::Map<Matrix> data(SUNMatrix m) {
  return Eigen::Map<Matrix>(SUNDenseMatrix_Data(m), SUNDenseMatrix_Rows(m), SUNDenseMatrix_Columns(m));
}
void useFastOperations(SUNMatrix m) {
  // CVODES keeps its saved Jacobian in a clone: give the clone these operations too.
  m->ops->clone = [](SUNMatrix from) {
    SUNMatrix copy = SUNDenseMatrix(SUNDenseMatrix_Rows(from), SUNDenseMatrix_Columns(from), from->sunctx);
    if (copy) useFastOperations(copy);
    return copy;
  };
  m->ops->copy = [](SUNMatrix from, SUNMatrix to) {
    data(to) = data(from);
    return 0;
  };
  m->ops->scaleaddi = [](realtype c, SUNMatrix a) {
    auto d = data(a);
    d *= c;
    d.diagonal().array() += 1.0;
    return 0;
  };
}

/// The system's right-hand side at (t, y[0..n)) into ydot (n = impl.y's size), with the
/// blow-up check: 0, 1 (recoverable: a smaller step may do) or -1 (the reason kept).
int evaluateRhs(Impl& impl, realtype t, const double* y, double* ydot) {
  ++impl.rhs_evaluations;
  impl.y = Eigen::Map<const Vector>(y, impl.y.size());
  if (!impl.y.allFinite() || impl.y.lpNorm<Eigen::Infinity>() > impl.blow_up_bound) {
    impl.last_error = "the solution left the bounded region (blow-up) at t = " + std::to_string(t);
    return -1;
  }
  try {
    if (impl.fused ? !impl.system->rhsWithQuadrature(t, impl.y, impl.ydot, impl.quad)
                   : !impl.system->rhs(t, impl.y, impl.ydot))
      return 1;
  } catch (const std::exception& e) {
    impl.last_error = e.what();
    return -1;
  }
  if (!impl.ydot.allFinite()) return 1;
  Eigen::Map<Vector>(ydot, impl.ydot.size()) = impl.ydot;
  if (impl.fused) Eigen::Map<Vector>(ydot + impl.ydot.size(), impl.quad.size()) = impl.quad;
  return 0;
}

/// The quadratures' integrands at (t, y[0..n)) into qdot (nq = impl.quad's size).
int evaluateQuadrature(Impl& impl, realtype t, const double* y, double* qdot) {
  impl.y = Eigen::Map<const Vector>(y, impl.y.size());
  try {
    if (!impl.system->quadrature(t, impl.y, impl.quad)) return 1;
  } catch (const std::exception& e) {
    impl.last_error = e.what();
    return -1;
  }
  Eigen::Map<Vector>(qdot, impl.quad.size()) = impl.quad;
  return 0;
}

int rhsCallback(realtype t, N_Vector y, N_Vector ydot, void* user) {
  return evaluateRhs(*static_cast<Impl*>(user), t, NV_DATA_S(y), NV_DATA_S(ydot));
}

int quadCallback(realtype t, N_Vector y, N_Vector qdot, void* user) {
  return evaluateQuadrature(*static_cast<Impl*>(user), t, NV_DATA_S(y), NV_DATA_S(qdot));
}

int jacCallback(realtype t, N_Vector y, N_Vector, SUNMatrix jac, void* user, N_Vector, N_Vector, N_Vector) {
  auto* impl = static_cast<Impl*>(user);
  const long n = impl->y.size();  // the system's (fused quadratures: no rows or columns)
  impl->y = view(y).head(n);
  const long rows = SUNDenseMatrix_Rows(jac);
  Eigen::Map<Matrix> j(SUNDenseMatrix_Data(jac), rows, rows);
  if (rows > n) j.setZero();
  try {
    return impl->system->jacobian(t, impl->y, j.topLeftCorner(n, n)) ? 0 : 1;
  } catch (const std::exception& e) {
    impl->last_error = e.what();
    return -1;
  }
}

int projCallback(realtype t, N_Vector ycur, N_Vector corr, realtype, N_Vector, void* user) {
  auto* impl = static_cast<Impl*>(user);
  Vector& projected = impl->projected;
  const long n = impl->y.size();  // fused quadratures are not projected
  projected = view(ycur).head(n);
  try {
    if (!impl->system->project(t, projected)) return 1;
  } catch (const std::exception& e) {
    impl->last_error = e.what();
    return -1;
  }
  view(corr).setZero();
  view(corr).head(n) = projected - view(ycur).head(n);
  return 0;
}

// The error weights 1 / (rtol |y_i| + atol) in one loop (CVODES' own builds them from
// five vector operations at every step).
/// The error test's scale of a component of value y (its weight's reciprocal).
double toleranceOf(double y, double rtol, double atol) { return rtol * std::abs(y) + atol; }

int errorWeights(N_Vector y, N_Vector ewt, void* user) {
  const auto* impl = static_cast<const Impl*>(user);
  const long n = NV_LENGTH_S(y);
  const double* yd = NV_DATA_S(y);
  double* wd = NV_DATA_S(ewt);
  const double rtol = impl->relative_tolerance, atol = impl->absolute_tolerance;
  for (long i = 0; i < n; ++i) {
    const double tolerance = toleranceOf(yd[i], rtol, atol);
    if (!(tolerance > 0.0)) return -1;  // as CVODES' own: a zero (or NaN) tolerance
    wd[i] = 1.0 / tolerance;
  }
  return 0;
}

void errCallback(int, const char*, const char*, char* msg, void* user) {
  static_cast<Impl*>(user)->solver_error = msg;
}

/// An empty SUNDIALS linear solver that owns `content` (deleted with it).
template <class Content>
SUNLinearSolver linearSolverOwning(SUNContext context, Content* content) {
  SUNLinearSolver s = SUNLinSolNewEmpty(context);
  if (!s) {
    delete content;
    return nullptr;
  }
  s->content = content;
  s->ops->initialize = [](SUNLinearSolver) { return 0; };
  s->ops->free = [](SUNLinearSolver self) {
    delete static_cast<Content*>(self->content);
    self->content = nullptr;
    SUNLinSolFreeEmpty(self);
    return 0;
  };
  return s;
}

/// A dense direct linear solver for CVODES' Newton matrices (partial-pivoting LU in
/// vectorized loops); the matrix stays a SUNDIALS dense matrix.
struct DenseDirectSolver {
  SmallLu lu;
  static DenseDirectSolver& of(SUNLinearSolver s) { return *static_cast<DenseDirectSolver*>(s->content); }
  static SUNLinearSolver create(SUNContext context) {
    SUNLinearSolver s = linearSolverOwning(context, new DenseDirectSolver);
    if (!s) return nullptr;
    s->ops->gettype = [](SUNLinearSolver) { return SUNLINEARSOLVER_DIRECT; };
    s->ops->setup = [](SUNLinearSolver self, SUNMatrix a) {
      const long n = SUNDenseMatrix_Rows(a);
      SmallLu& lu = of(self).lu;
      // A singular Newton matrix (a zero pivot): recoverable, CVODES retries with a
      // smaller step.
      if (!lu.compute(Eigen::Map<const Matrix>(SUNDenseMatrix_Data(a), n, n))) return 1;
      const double scale = lu.matrixLU().cwiseAbs().maxCoeff();
      return lu.matrixLU().diagonal().cwiseAbs().minCoeff() > 1e-14 * scale ? 0 : 1;
    };
    s->ops->solve = [](SUNLinearSolver self, SUNMatrix, N_Vector x, N_Vector b, realtype) {
      if (x != b) view(x) = view(b);
      of(self).lu.solveInPlace(view(x));
      return 0;
    };
    return s;
  }
};

/// A matrix-embedded linear solver for CVODES' Newton systems: the system solves them
/// with its own structure (OdeSystem::setupNewton, solveNewton). CVODES calls no setup
/// for such a solver; its set-up is renewed here, as CVODES' own Jacobian reuse does,
/// when it is 20 steps old or a Newton iteration failed to converge since.
struct StructuredNewtonSolver {
  void* mem = nullptr;
  Impl* impl = nullptr;
  long setup_step = -1, setup_failures = 0;
  Vector b;
  static StructuredNewtonSolver& of(SUNLinearSolver s) { return *static_cast<StructuredNewtonSolver*>(s->content); }
  static SUNLinearSolver create(SUNContext context, void* mem, Impl* impl) {
    auto* content = new StructuredNewtonSolver;
    content->mem = mem;
    content->impl = impl;
    SUNLinearSolver s = linearSolverOwning(context, content);
    if (!s) return nullptr;
    s->ops->gettype = [](SUNLinearSolver) { return SUNLINEARSOLVER_MATRIX_EMBEDDED; };
    s->ops->solve = [](SUNLinearSolver self, SUNMatrix, N_Vector x, N_Vector rhs, realtype) {
      return of(self).solve(x, rhs);
    };
    return s;
  }
  int solve(N_Vector x, N_Vector rhs) {
    realtype t = 0.0, gamma = 0.0, rl1 = 0.0;
    N_Vector ypred = nullptr, yn = nullptr, fn = nullptr, zn1 = nullptr;
    void* user = nullptr;
    if (CVodeGetNonlinearSystemData(mem, &t, &ypred, &yn, &fn, &gamma, &rl1, &zn1, &user) != CV_SUCCESS)
      return SUNLS_MEM_NULL;
    long steps = 0, failures = 0;
    CVodeGetNumSteps(mem, &steps);
    CVodeGetNumNonlinSolvConvFails(mem, &failures);
    try {
      if (setup_step < 0 || steps >= setup_step + 20 || failures != setup_failures) {
        impl->y = view(ypred);
        if (!impl->system->setupNewton(t, impl->y)) return SUNLS_PACKAGE_FAIL_REC;
        setup_step = steps;
        setup_failures = failures;
      }
      b = view(rhs);
      if (!impl->system->solveNewton(gamma, b)) return SUNLS_PACKAGE_FAIL_REC;
    } catch (const std::exception& e) {
      impl->last_error = e.what();
      return SUNLS_PACKAGE_FAIL_UNREC;
    }
    view(x) = b;
    return SUNLS_SUCCESS;
  }
};

/// RAII for the CVODES objects of one integration.
struct CvodesRun {
  void* mem = nullptr;
  N_Vector y = nullptr, q = nullptr, dky = nullptr;
  SUNMatrix matrix = nullptr;
  SUNLinearSolver solver = nullptr;
  SUNNonlinearSolver fixed_point = nullptr;
  ~CvodesRun() {
    if (fixed_point) SUNNonlinSolFree(fixed_point);
    if (solver) SUNLinSolFree(solver);
    if (matrix) SUNMatDestroy(matrix);
    if (y) N_VDestroy(y);
    if (q) N_VDestroy(q);
    if (dky) N_VDestroy(dky);
    if (mem) CVodeFree(&mem);
  }
};

/// Grid times strictly between t0 and t1 in the direction of integration, then t1.
std::vector<double> stopTimes(const std::vector<double>& grid, double t0, double t1) {
  const double direction = t1 >= t0 ? 1.0 : -1.0;
  std::vector<double> stops;
  for (double g : grid)
    if ((g - t0) * direction > 1e-12 && (t1 - g) * direction > 1e-12) stops.push_back(g);
  if (direction < 0) std::reverse(stops.begin(), stops.end());
  stops.push_back(t1);
  return stops;
}

/// Knots (t, y, y') in integration order, handed to a DenseTrajectory in increasing
/// time without a copy (a backward run's are reversed in place).
class KnotRecord {
 public:
  KnotRecord(int n, size_t expected) : n_(n) {
    t_.reserve(expected);
    y_.reserve(expected * n);
    d_.reserve(expected * n);
  }
  void keep(double t, const Eigen::Ref<const Vector>& y, const Eigen::Ref<const Vector>& d) {
    t_.push_back(t);
    y_.insert(y_.end(), y.data(), y.data() + n_);
    d_.insert(d_.end(), d.data(), d.data() + n_);
  }
  void moveInto(DenseTrajectory& record, bool backward) {
    if (backward) {
      std::reverse(t_.begin(), t_.end());
      reverseBlocks(y_, n_);
      reverseBlocks(d_, n_);
    }
    record.assign(std::move(t_), std::move(y_), std::move(d_));
  }

 private:
  int n_;
  std::vector<double> t_, y_, d_;
};

/// Step ends held back while a grid interval is open (IntegratorSettings::
/// record_refinement): recorded only if the cubic Hermite through the interval's grid
/// knots misses one of them by more than `factor` times the tolerance (weighted RMS).
class RefinementBuffer {
 public:
  RefinementBuffer(int n, double factor) : n_(n), factor_(factor), y0_(n), d0_(n), hermite_(n) {}
  bool active() const { return factor_ > 0.0; }
  void setOpeningKnot(double t, const Vector& y, const Vector& d) {
    t0_ = t;
    y0_ = y;
    d0_ = d;
    t_.clear();
    y_.clear();
    d_.clear();
  }
  void add(double t, const Eigen::Ref<const Vector>& y, const Eigen::Ref<const Vector>& d) {
    t_.push_back(t);
    y_.insert(y_.end(), y.data(), y.data() + n_);
    d_.insert(d_.end(), d.data(), d.data() + n_);
    ++held_;
  }
  /// Whether the Hermite from the opening knot to (t1, y1, d1) misses a held step end.
  bool missedByHermite(double t1, const Vector& y1, const Vector& d1, double rtol, double atol) {
    const double h = t1 - t0_;
    for (size_t i = 0; i < t_.size(); ++i) {
      cubicHermite((t_[i] - t0_) / h, h, y0_, d0_, y1, d1, hermite_);
      const Eigen::Map<const Vector> yi(y_.data() + i * n_, n_);
      double sum = 0.0;
      for (int j = 0; j < n_; ++j) {
        const double e = (hermite_[j] - yi[j]) / toleranceOf(yi[j], rtol, atol);
        sum += e * e;
      }
      if (!(std::sqrt(sum / n_) <= factor_)) return true;
    }
    return false;
  }
  /// keep(t, y, y') for every held step end, in order.
  template <class Keep>
  void flush(Keep keep) {
    for (size_t i = 0; i < t_.size(); ++i) {
      held_y_ = Eigen::Map<const Vector>(y_.data() + i * n_, n_);
      keep(t_[i], held_y_, Eigen::Map<const Vector>(d_.data() + i * n_, n_));
    }
    kept_ += static_cast<long>(t_.size());
  }
  long held() const { return held_; }
  long kept() const { return kept_; }

 private:
  int n_;
  double factor_;
  double t0_ = 0.0;
  Vector y0_, d0_, hermite_, held_y_;
  std::vector<double> t_, y_, d_;
  long held_ = 0, kept_ = 0;
};

/// The outcome before the first step: at t0 with y0 and zero quadratures.
IntegrationOutcome initialOutcome(double t0, const Vector& y0, int quadratures) {
  IntegrationOutcome out;
  out.time_reached = t0;
  out.final_state = y0;
  out.quadrature = Vector::Zero(quadratures);
  return out;
}

/// `out` failed: `what`, with the root cause (our callbacks' error, else SUNDIALS').
IntegrationOutcome failed(IntegrationOutcome out, const Impl& impl, const std::string& what) {
  out.status = IntegrationStatus::kFailed;
  out.message = what + (impl.last_error.empty() ? (impl.solver_error.empty() ? "" : ": " + impl.solver_error)
                                                 : ": " + impl.last_error);
  return out;
}

IntegrationOutcome cancelled(IntegrationOutcome out) {
  out.status = IntegrationStatus::kCancelled;
  out.message = "cancelled";
  return out;
}

/// Takes the settings' tolerances for the error weights; false if one is negative.
bool useTolerances(Impl& impl, const IntegratorSettings& settings) {
  if (!(settings.absolute_tolerance >= 0.0) || !(settings.relative_tolerance >= 0.0)) return false;
  impl.relative_tolerance = settings.relative_tolerance;
  impl.absolute_tolerance = settings.absolute_tolerance;
  return true;
}

/// The step budget: max_steps from the settings, or per second of the interval plus the
/// grid's stops.
long stepBudget(const IntegratorSettings& settings, double t0, double t1, size_t grid_size) {
  return settings.max_steps > 0 ? settings.max_steps
                                : static_cast<long>(settings.max_steps_per_second * std::abs(t1 - t0)) +
                                      static_cast<long>(grid_size) + 10;
}

/// Empty if `steps` taken by t are within the budget (prorated: see IntegratorSettings),
/// else why not.
std::string overBudget(long steps, long max_steps, double floor, double t0, double t1, double t) {
  const double covered = floor >= 1.0 ? 1.0 : std::abs((t - t0) / (t1 - t0));
  const double budget = max_steps * (floor + (1.0 - floor) * covered);
  if (steps <= std::min(budget, static_cast<double>(max_steps))) return {};
  return "more than " + std::to_string(static_cast<long>(budget)) + " steps by t = " + std::to_string(t) +
         (covered < 1.0 ? " (budget in proportion to the interval covered)" : "");
}

// ---------------------------------------------------------------------------
// ARKODE's explicit Runge-Kutta (Cash-Karp 5(4)) for non-stiff systems whose
// right-hand side changes law at the grid times: a one-step method restarts there at
// no cost (no multistep history to rebuild), where CVODES' BDF history spans every
// kink and drops its order and step after each one (the arm's sampled-input
// projection: 13 BDF steps a 10 ms sample). The quadratures ride along as extra
// components (error-controlled with the solution); the projection onto the manifold,
// if any, is applied at the grid times (see IntegratorSettings::explicit_runge_kutta).
/// The state is (y, quadratures): the integrands are the quadratures' derivatives.
int erkRhs(realtype t, N_Vector y, N_Vector ydot, void* user) {
  Impl& impl = *static_cast<Impl*>(user);
  const int flag = evaluateRhs(impl, t, NV_DATA_S(y), NV_DATA_S(ydot));  // fused: with the integrands
  if (flag != 0 || impl.quad.size() == 0 || impl.fused) return flag;
  return evaluateQuadrature(impl, t, NV_DATA_S(y), NV_DATA_S(ydot) + impl.y.size());
}

struct ErkRun {
  void* mem = nullptr;
  N_Vector y = nullptr, dky = nullptr;
  ~ErkRun() {
    if (y) N_VDestroy(y);
    if (dky) N_VDestroy(dky);
    if (mem) ERKStepFree(&mem);
  }
};
}  // namespace

IntegrationOutcome CvodesIntegrator::integrateExplicit(OdeSystem& system, double t0, double t1, const Vector& y0,
                                                       const std::vector<double>& grid,
                                                       const IntegratorSettings& settings, DenseTrajectory* record,
                                                       const std::atomic<bool>* cancel) {
  const int n = system.dimension(), nq = system.quadratureDimension();
  const double direction = t1 >= t0 ? 1.0 : -1.0;
  Impl& impl = *impl_;
  const bool debug = std::getenv("MORPH_DEBUG_INTEGRATOR") != nullptr;
  const auto clock_start = debug ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point();
  IntegrationOutcome out = initialOutcome(t0, y0, nq);
  auto fail = [&](const std::string& what) { return failed(out, impl, what); };
  if (record) *record = DenseTrajectory(n);

  impl.fused = nq > 0 && settings.quadrature_with_rhs && system.quadratureWithRhs();
  ErkRun run;
  run.y = N_VNew_Serial(n + nq, impl.context);
  run.dky = N_VNew_Serial(n + nq, impl.context);
  useFastOperations(run.y);
  useFastOperations(run.dky);
  Eigen::Map<Vector> state(N_VGetArrayPointer(run.y), n + nq);
  state.head(n) = y0;
  state.tail(nq).setZero();
  run.mem = ERKStepCreate(erkRhs, t0, run.y, impl.context);
  if (!run.mem) return fail("ERKStepCreate failed");
  ERKStepSetErrHandlerFn(run.mem, errCallback, &impl);
  ERKStepSetUserData(run.mem, &impl);
  // Cash and Karp's 6-stage 5(4) pair: on the arm's resampling 9931 right-hand sides,
  // against Dormand-Prince's 7-stage pair's 11306 (its first-same-as-last stage is lost at
  // every restart) and Fehlberg's 6-stage pair's 12807; re-integration error over a
  // sample 8.7e-9 (Dormand-Prince 1.7e-8).
  ERKStepSetTableNum(run.mem, ARKODE_CASH_KARP_6_4_5);
  if (!useTolerances(impl, settings)) return fail("the integrator tolerances must not be negative");
  ERKStepWFtolerances(run.mem, errorWeights);  // over (y, quadratures)
  ERKStepSetMaxStep(run.mem, settings.max_step);
  const long max_steps = stepBudget(settings, t0, t1, grid.size());
  ERKStepSetMaxNumSteps(run.mem, max_steps);

  const std::vector<double> stops = stopTimes(grid, t0, t1);
  Vector y_now = y0, ydot(n), y_grid(n);
  KnotRecord knots(n, record ? (settings.report_every_step ? 3 : 1) * (stops.size() + 1) : 0);
  // Reports a time to the system, and keeps it as a knot with the derivative of the
  // step's interpolant there if there is a record.
  auto report = [&](double tk, const Vector& yk, bool on_grid) {
    if (!record) return system.onStep(tk, yk, on_grid);
    ERKStepGetDky(run.mem, tk, 1, run.dky);
    const Eigen::Map<const Vector> derivative(N_VGetArrayPointer(run.dky), n);
    system.onRecordedStep(tk, yk, derivative, on_grid);
    knots.keep(tk, yk, derivative);
  };
  system.onStep(t0, y_now, true);  // before any right-hand side (it may set the system up)
  if (record) {
    if (!system.rhs(t0, y_now, ydot)) return fail("the right-hand side failed at the initial time");
    knots.keep(t0, y_now, ydot);
  }
  size_t next = 0;
  ERKStepSetStopTime(run.mem, settings.steps_end_on_grid ? stops[0] : t1);
  const double eps = 1e-12 * std::max(1.0, std::abs(t1));
  double t = t0;
  while (true) {
    if (stopRequested(cancel)) return cancelled(out);
    const int flag = ERKStepEvolve(run.mem, t1, run.y, &t, ARK_ONE_STEP);
    if (flag < 0) return fail("ARKODE (explicit Runge-Kutta) failed at t = " + std::to_string(t));
    const std::string over = overBudget(++out.steps, max_steps, settings.prorated_budget_floor, t0, t1, t);
    if (!over.empty()) return fail(over);
    while (next + 1 < stops.size() && (t - stops[next]) * direction > eps) {  // grid times passed
      const double tg = stops[next++];
      ERKStepGetDky(run.mem, tg, 0, run.dky);
      y_grid = Eigen::Map<const Vector>(N_VGetArrayPointer(run.dky), n);
      if (system.hasProjection() && !system.project(tg, y_grid))
        return fail("the interpolated solution cannot be projected at t = " + std::to_string(tg));
      report(tg, y_grid, true);
    }
    y_now = state.head(n);
    const bool on_grid = std::abs(t - stops[next]) <= eps;
    if (on_grid) t = stops[next];
    // Onto the manifold at the grid times (every step end if steps do not end there),
    // restarting from the projected state: free for a one-step method but for the
    // first stage's evaluation.
    bool restart = false;
    if (system.hasProjection() && (on_grid || !settings.steps_end_on_grid)) {
      const Vector before = y_now;
      if (!system.project(t, y_now)) return fail("the solution cannot be projected at t = " + std::to_string(t));
      restart = (y_now - before).lpNorm<Eigen::Infinity>() > 0.0;
    }
    if (on_grid || settings.report_every_step) {
      report(t, y_now, on_grid);
    }
    out.time_reached = t;
    if (on_grid && ++next == stops.size()) break;
    if ((on_grid && settings.steps_end_on_grid) || restart) {
      // A restart on the grid tries the whole interval to the next stop (the error test
      // shortens it if need be): ARKODE's next step there is the remainder it cut to land
      // on this stop, which left every sample two steps, a short and a long one, whatever
      // the method's order (the arm's resampling with Dormand-Prince: 2081 steps and 15506
      // right-hand sides; so 1199 and 11306).
      realtype h_next = 0.0;
      ERKStepGetCurrentStep(run.mem, &h_next);
      if (on_grid && settings.steps_end_on_grid)
        h_next = direction * std::min(settings.max_step, std::abs(stops[next] - t));
      state.head(n) = y_now;
      ERKStepReset(run.mem, t, run.y);
      ERKStepSetInitStep(run.mem, h_next);
      ERKStepSetStopTime(run.mem, settings.steps_end_on_grid ? stops[next] : t1);  // a reset clears it
    }
  }
  if (record) knots.moveInto(*record, direction < 0);
  out.final_state = y_now;
  out.quadrature = state.tail(nq);
  out.rhs_evaluations = impl.rhs_evaluations;
  if (debug)
    std::fprintf(stderr, "integrate (explicit RK) n=%d [%g -> %g]: steps %ld rhs %ld  %.4f s\n", n, t0, t1, out.steps,
                 impl.rhs_evaluations, std::chrono::duration<double>(std::chrono::steady_clock::now() - clock_start).count());
  return out;
}

CvodesIntegrator::CvodesIntegrator() : impl_(new Impl) {
  if (SUNContext_Create(nullptr, &impl_->context) != 0) throw MorphError("SUNDIALS: cannot create a context");
}

CvodesIntegrator::~CvodesIntegrator() { SUNContext_Free(&impl_->context); }

IntegrationOutcome CvodesIntegrator::integrate(OdeSystem& system, double t0, double t1, const Vector& y0,
                                               const std::vector<double>& grid, const IntegratorSettings& settings,
                                               DenseTrajectory* record, const std::atomic<bool>* cancel) {
  const int n = system.dimension(), nq = system.quadratureDimension();
  const double direction = t1 >= t0 ? 1.0 : -1.0;
  Impl& impl = *impl_;
  impl.system = &system;
  impl.y.resize(n);
  impl.ydot.resize(n);
  impl.quad.resize(nq);
  impl.blow_up_bound = settings.blow_up_bound;
  impl.last_error.clear();
  impl.solver_error.clear();
  impl.rhs_evaluations = 0;
  if (settings.explicit_runge_kutta) return integrateExplicit(system, t0, t1, y0, grid, settings, record, cancel);

  const bool debug = std::getenv("MORPH_DEBUG_INTEGRATOR") != nullptr;
  const auto clock_start = debug ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point();
  IntegrationOutcome out = initialOutcome(t0, y0, nq);
  auto fail = [&](const std::string& what) { return failed(out, impl, what); };
  if (record) *record = DenseTrajectory(n);

  // Quadratures that share the right-hand side's work ride in the state (dense BDF).
  impl.fused = nq > 0 && settings.quadrature_with_rhs && system.quadratureWithRhs() && settings.stiff &&
               !(settings.structured_newton && system.hasNewtonSolver());
  const int ny = impl.fused ? n + nq : n;  // CVODES' state
  CvodesRun run;
  run.y = N_VNew_Serial(ny, impl.context);
  run.dky = N_VNew_Serial(ny, impl.context);
  useFastOperations(run.y);  // CVODES' own vectors are clones of y
  useFastOperations(run.dky);
  view(run.y).head(n) = y0;
  view(run.y).tail(ny - n).setZero();
  const Eigen::Map<const Vector> dky(N_VGetArrayPointer(run.dky), n);  // the system's part of CVodeGetDky's
  run.mem = CVodeCreate(settings.stiff ? CV_BDF : CV_ADAMS, impl.context);
  if (!run.mem) return fail("CVodeCreate failed");
  CVodeSetErrHandlerFn(run.mem, errCallback, &impl);
  if (CVodeInit(run.mem, rhsCallback, t0, run.y) != CV_SUCCESS) return fail("CVodeInit failed");
  CVodeSetUserData(run.mem, &impl);
  if (!useTolerances(impl, settings)) return fail("the integrator tolerances must not be negative");
  CVodeWFtolerances(run.mem, errorWeights);
  CVodeSetMaxStep(run.mem, settings.max_step);
  const long max_steps = stepBudget(settings, t0, t1, grid.size());
  CVodeSetMaxNumSteps(run.mem, max_steps);
  if (settings.stiff && settings.structured_newton && system.hasNewtonSolver()) {
    run.solver = StructuredNewtonSolver::create(impl.context, run.mem, &impl);
    CVodeSetLinearSolver(run.mem, run.solver, nullptr);
    if (system.hasProjection()) CVodeSetProjFn(run.mem, projCallback);
  } else if (settings.stiff) {
    run.matrix = SUNDenseMatrix(ny, ny, impl.context);
    useFastOperations(run.matrix);  // and CVODES' saved copy is its clone
    run.solver = DenseDirectSolver::create(impl.context);
    CVodeSetLinearSolver(run.mem, run.solver, run.matrix);
    if (system.hasJacobian()) CVodeSetJacFn(run.mem, jacCallback);
    if (system.hasProjection()) CVodeSetProjFn(run.mem, projCallback);
  } else {
    run.fixed_point = SUNNonlinSol_FixedPoint(run.y, 0, impl.context);
    CVodeSetNonlinearSolver(run.mem, run.fixed_point);
  }
  if (nq > 0 && !impl.fused) {
    run.q = N_VNew_Serial(nq, impl.context);
    useFastOperations(run.q);
    N_VConst(0.0, run.q);
    CVodeQuadInit(run.mem, quadCallback, run.q);
    // The quadratures (a cost, Dh.zeta) take part in the step control: a running cost
    // can vary faster than the state (a busy desired trajectory along a quiet
    // trajectory), and without control CVODES' long steps missed 43 % of a puppet
    // window's cost.
    CVodeQuadSStolerances(run.mem, settings.relative_tolerance, settings.absolute_tolerance);
    CVodeSetQuadErrCon(run.mem, SUNTRUE);
  }

  const std::vector<double> stops = stopTimes(grid, t0, t1);
  Vector y_now = y0;
  // The grid's knots, and as many again for step ends (no regrowth copies).
  KnotRecord knots(n, record ? (settings.report_every_step ? 2 : 1) * (stops.size() + 1) : 0);
  system.onStep(t0, y_now, true);  // before any right-hand side (it may set the system up)
  if (record) {
    if (!system.rhs(t0, y_now, impl.ydot)) return fail("the right-hand side failed at the initial time");
    knots.keep(t0, y_now, impl.ydot);
  }
  // Grid storage with refinement: the step ends since the last grid knot wait here
  // until the interval's closing knot shows whether the grid's Hermite misses them.
  RefinementBuffer pending(n, record && !settings.report_every_step && settings.record_refinement > 0.0
                                  ? settings.record_refinement : 0.0);
  if (pending.active()) pending.setOpeningKnot(t0, y_now, impl.ydot);
  auto closeInterval = [&](double tk, const Vector& yk, const Vector& dk) {
    if (!pending.active()) return;
    if (pending.missedByHermite(tk, yk, dk, impl.relative_tolerance, impl.absolute_tolerance))
      pending.flush([&](double ti, const Vector& yi, const Eigen::Ref<const Vector>& di) {
        system.onRecordedStep(ti, yi, di, false);
        knots.keep(ti, yi, di);
      });
    pending.setOpeningKnot(tk, yk, dk);
  };
  // Steps end on the grid times only if asked (inputs that change law there); otherwise
  // the grid values come from CVODES' interpolant, projected onto the manifold.
  size_t next = 0;
  CVodeSetStopTime(run.mem, settings.steps_end_on_grid ? stops[0] : t1);
  const double eps = 1e-12 * std::max(1.0, std::abs(t1));
  Vector y_grid(n);
  double t = t0;
  while (true) {
    if (stopRequested(cancel)) return cancelled(out);
    const int flag = CVode(run.mem, t1, run.y, &t, CV_ONE_STEP);
    if (flag < 0) return fail("CVODES failed at t = " + std::to_string(t));
    ++out.steps;
    const std::string over = overBudget(out.steps, max_steps, settings.prorated_budget_floor, t0, t1, t);
    if (!over.empty()) return fail(over);
    // Grid times passed inside this step, from the interpolant.
    while (next + 1 < stops.size() && (t - stops[next]) * direction > eps) {
      const double tg = stops[next++];
      CVodeGetDky(run.mem, tg, 0, run.dky);
      y_grid = dky;
      if (system.hasProjection() && !system.project(tg, y_grid))
        return fail("the interpolated solution cannot be projected at t = " + std::to_string(tg));
      if (record) {
        CVodeGetDky(run.mem, tg, 1, run.dky);
        closeInterval(tg, y_grid, dky);
        system.onRecordedStep(tg, y_grid, dky, true);
        knots.keep(tg, y_grid, dky);
      } else {
        system.onStep(tg, y_grid, true);
      }
    }
    y_now = view(run.y).head(n);
    const bool on_grid = std::abs(t - stops[next]) <= eps;
    if (on_grid) t = stops[next];
    if (on_grid || settings.report_every_step) {
      if (record) {
        CVodeGetDky(run.mem, t, 1, run.dky);
        closeInterval(t, y_now, dky);
        system.onRecordedStep(t, y_now, dky, on_grid);
        knots.keep(t, y_now, dky);
      } else {
        system.onStep(t, y_now, on_grid);
      }
    } else if (pending.active()) {  // held with the step's derivative (its interpolant is gone later)
      CVodeGetDky(run.mem, t, 1, run.dky);
      pending.add(t, y_now, dky);
    }
    out.time_reached = t;
    if (on_grid) {
      if (++next == stops.size()) break;
      if (settings.steps_end_on_grid) CVodeSetStopTime(run.mem, stops[next]);
    }
  }
  if (record) knots.moveInto(*record, direction < 0);
  out.final_state = y_now;
  if (impl.fused) {
    out.quadrature = view(run.y).tail(nq);
  } else if (nq > 0) {
    double tq = 0.0;
    CVodeGetQuad(run.mem, &tq, run.q);
    out.quadrature = view(run.q);
  }
  out.rhs_evaluations = impl.rhs_evaluations;
  if (debug) {
    long nje = 0, nni = 0;
    CVodeGetNumJacEvals(run.mem, &nje);
    CVodeGetNumNonlinSolvIters(run.mem, &nni);
    std::fprintf(stderr, "integrate n=%d [%g -> %g]: steps %ld rhs %ld jac %ld newton %ld  %.4f s", n, t0, t1, out.steps,
                 impl.rhs_evaluations, nje, nni, std::chrono::duration<double>(std::chrono::steady_clock::now() - clock_start).count());
    if (pending.active()) std::fprintf(stderr, "  (refinement: %ld of %ld step ends kept)", pending.kept(), pending.held());
    std::fprintf(stderr, "\n");
  }
  return out;
}

}  // namespace marionette_morph
