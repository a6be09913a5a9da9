#include "marionette_morph/pronto/lq_solvers.hpp"

#include "marionette_morph/core/lyapunov.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <optional>
#include <cstdio>
#include <thread>

namespace marionette_morph {

namespace {
/// Products of up to this many multiply-adds (the arm's 2 x 8 blocks) run as
/// coefficient loops: Eigen's general product kernels cost several hundred
/// instructions a call in dispatch and packing at these sizes; larger ones (the
/// puppet's) keep the blocked kernels.
constexpr long kSmallProduct = 4096;

/// out = lhs * rhs.
template <class Out, class Lhs, class Rhs>
void assignProduct(Out&& out, const Lhs& lhs, const Rhs& rhs) {
  if (lhs.rows() * lhs.cols() * rhs.cols() <= kSmallProduct)
    out.noalias() = lhs.lazyProduct(rhs);
  else
    out.noalias() = lhs * rhs;
}

/// out = ft m.middleRows(first, count), ft (rows x count) the transpose of the dense
/// rows, plus the structural identity block: row i >= shifted_from also gets m's row
/// i + shift. Small ones entry by entry (the arm's 2- and 8-row products: loops over
/// the rows, vectorized, cost more in set-up than their few multiply-adds).
void transposedRowsTimes(const Eigen::Ref<const Matrix>& ft, const Eigen::Ref<const Matrix>& m, int first, int count,
                         int shifted_from, int shift, Matrix& out) {
  const int rows = static_cast<int>(ft.rows()), cols = static_cast<int>(m.cols());
  if (static_cast<long>(rows) * count * cols > kSmallProduct) {
    out.noalias() = ft * m.middleRows(first, count);
    out.bottomRows(rows - shifted_from) += m.middleRows(shifted_from + shift, rows - shifted_from);
    return;
  }
  out.resize(rows, cols);
  const double* __restrict ft_data = ft.data();
  const long ft_stride = ft.outerStride();
  for (int j = 0; j < cols; ++j) {
    const double* __restrict m_col = m.data() + static_cast<long>(j) * m.outerStride();
    double* __restrict out_col = out.data() + static_cast<long>(j) * rows;
    for (int i = 0; i < rows; ++i) {  // each entry summed once, written once
      double sum = i >= shifted_from ? m_col[i + shift] : 0.0;
      for (int k = 0; k < count; ++k) sum += ft_data[i + k * ft_stride] * m_col[first + k];
      out_col[i] = sum;
    }
  }
}
}  // namespace


// ---------------------------------------------------------------------------
void parallelFor(int count, int threads, const std::function<void(int first, int stride)>& work) {
  const int workers = std::max(1, std::min(threads, count));
  std::vector<std::thread> pool;
  std::exception_ptr failure;
  std::mutex failure_mutex;
  auto guarded = [&](int first) {
    try {
      work(first, workers);
    } catch (...) {
      std::lock_guard<std::mutex> lock(failure_mutex);
      if (!failure) failure = std::current_exception();
    }
  };
  for (int w = 1; w < workers; ++w) pool.emplace_back(guarded, w);
  guarded(0);
  for (std::thread& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
}

namespace {
/// Sorted `times` thinned to knots at least `spacing` apart, keeping the first and the last.
std::vector<double> thinnedTimes(const std::vector<double>& times, double spacing) {
  std::vector<double> thinned;
  for (double t : times)
    if (thinned.empty() || t - thinned.back() >= spacing - 1e-12) thinned.push_back(t);
  if (times.back() - thinned.back() > 1e-9) thinned.push_back(times.back());
  return thinned;
}
}  // namespace

LocalModel::LocalModel(const MorphProblem& problem, const TrajectoryPair& iterate, int threads, double spacing)
    : problem_(problem), iterate_(iterate), cost_(problem.makeCost()),
      cached_time_(std::numeric_limits<double>::quiet_NaN()),
      cost_derivatives_time_{std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN()},
      spacing_(spacing) {
  const Model& model = *problem.model;
  const int nq = model.numConfiguration(), nd = model.numDynamic(), nx = model.numState(), nu = model.numInput();
  x.resize(nx);
  u.resize(nu);
  // Knot times: the grid and the iterate's knots, thinned to `spacing`, with both ends.
  std::vector<double> times = problem.grid;
  times.insert(times.end(), iterate.x.times().begin(), iterate.x.times().end());
  std::sort(times.begin(), times.end());
  times = thinnedTimes(times, spacing);
  const int count = static_cast<int>(times.size());
  Matrix states(nx, count), inputs(nu, count);  // gathered serially: segment caches
  for (int k = 0; k < count; ++k) {
    iterate_.x.evaluate(times[k], states.col(k));
    iterate_.u.evaluate(times[k], inputs.col(k));
  }
  // A cost on the tensions reads their Jacobian from the same table, and the tensions
  // themselves (unless a term needs them exactly: LocalModel::at).
  const int ns = cost_.dependsOnTensions() ? model.numStrings() : 0;
  Matrix rows(nd * (nx + nu) + ns * (nx + nu + 1), count);
  parallelFor(count, threads, [&](int first, int stride) {
    ModelData data(model);
    for (int k = first; k < count; k += stride) {
      computeDynamicsDerivatives(model, data, states.col(k), inputs.col(k));
      // Transposed (A's and B's dynamic rows as columns): the products A'm, B'm read them so.
      Eigen::Map<Matrix>(rows.col(k).data(), nx, nd) = data.A.middleRows(nq, nd).transpose();
      Eigen::Map<Matrix>(rows.col(k).data() + nd * nx, nu, nd) = data.B.middleRows(nq, nd).transpose();
      if (ns == 0) continue;
      Eigen::Map<Matrix>(rows.col(k).data() + nd * (nx + nu), ns, nx + nu) = data.tension_jacobian;
      rows.col(k).tail(ns) = data.tension;
    }
  });
  linearization_table_ = CubicSpline(std::move(times), std::move(rows));
  // The structural part, fixed: q' = qdot, q_kin'' = u (the dynamic rows come from the
  // table at the current time).
  a_full_ = Matrix::Zero(nx, nx);
  a_full_.topRightCorner(nq, nq).setIdentity();
  b_full_ = Matrix::Zero(nx, nu);
  b_full_.bottomRows(nu).setIdentity();
  buffer_.setZero(linearization_table_.dimension());
  if (cost_.needsExactTensions()) tension_data_.emplace(model);
}

LocalModel::LocalModel(const LocalModel& other, const MorphProblem& problem, const TrajectoryPair& iterate)
    : x(other.x), u(other.u), a(other.a), b(other.b), problem_(problem), iterate_(iterate),
      cost_(problem.makeCost()), cached_time_(std::numeric_limits<double>::quiet_NaN()),
      cost_derivatives_time_{std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN()},
      spacing_(other.spacing_),
      linearization_table_(other.linearization_table_), buffer_(other.buffer_), tension_data_(other.tension_data_),
      tensions_(other.tensions_), a_full_(other.a_full_), b_full_(other.b_full_), newton_(other.newton_) {}

void LocalModel::at(double t) {
  if (t == cached_time_) return;
  iterate_.x.evaluate(t, x);
  iterate_.u.evaluate(t, u);
  linearization_table_.evaluate(t, buffer_);
  full_current_ = false;
  if (cost_.dependsOnTensions()) {
    // The tensions exactly where a term needs them (a barrier on them turns sharply
    // near its limit: an interpolated tension moves the turn; 5 us a point on the
    // puppet), else from the table; their Jacobian from the table.
    const int ns = problem_.model->numStrings();
    if (tension_data_) {
      computeDynamics(*problem_.model, *tension_data_, x, u);
      tensions_ = tension_data_->tension;
    } else {
      tensions_ = buffer_.tail(ns);
    }
    cost_.runningGradient(t, x, u, tensions_, tensionJacobian(), a, b);
  } else {
    cost_.runningGradient(t, x, u, a, b);
  }
  cached_time_ = t;
}


Eigen::Map<const Matrix> LocalModel::tensionJacobian() const {
  const Model& model = *problem_.model;
  const int ns = model.numStrings(), nxu = model.numState() + model.numInput();
  return Eigen::Map<const Matrix>(buffer_.data() + model.numDynamic() * nxu, ns, nxu);
}

const CostDerivatives& LocalModel::costDerivatives(Hessian kind) {
  const int k = kind == Hessian::kFull ? 1 : 0;
  if (cost_derivatives_time_[k] != cached_time_) {
    if (cost_.dependsOnTensions())
      cost_.runningDerivatives(cached_time_, x, u, tensions_, tensionJacobian(), kind, cost_derivatives_[k]);
    else
      cost_.runningDerivatives(cached_time_, x, u, kind, cost_derivatives_[k]);
    cost_derivatives_time_[k] = cached_time_;
  }
  return cost_derivatives_[k];
}

void LocalModel::fillFullJacobians() const {
  if (full_current_) return;
  const Model& model = *problem_.model;
  const int nq = model.numConfiguration(), nd = model.numDynamic(), nx = model.numState(), nu = model.numInput();
  a_full_.middleRows(nq, nd) = Eigen::Map<const Matrix>(buffer_.data(), nx, nd).transpose();
  b_full_.middleRows(nq, nd) = Eigen::Map<const Matrix>(buffer_.data() + nd * nx, nu, nd).transpose();
  full_current_ = true;
}

const Matrix& LocalModel::A() const {
  fillFullJacobians();
  return a_full_;
}

const Matrix& LocalModel::B() const {
  fillFullJacobians();
  return b_full_;
}

void LocalModel::multiplyATranspose(const Eigen::Ref<const Matrix>& m, Matrix& out) const {
  const Model& model = *problem_.model;
  const int nq = model.numConfiguration(), nd = model.numDynamic();
  const Eigen::Map<const Matrix> a_dynamic_t(buffer_.data(), model.numState(), nd);
  transposedRowsTimes(a_dynamic_t, m, nq, nd, nq, -nq, out);  // + (0; q rows of m): q' = qdot
}

void LocalModel::multiplyBTranspose(const Eigen::Ref<const Matrix>& m, Matrix& out) const {
  const Model& model = *problem_.model;
  const int nq = model.numConfiguration(), nd = model.numDynamic();
  const Eigen::Map<const Matrix> b_dynamic_t(buffer_.data() + nd * model.numState(), model.numInput(), nd);
  transposedRowsTimes(b_dynamic_t, m, nq, nd, 0, nq + nd, out);  // + kinematic acceleration rows: q_kin'' = u
}

void LocalModel::multiplyA(const Vector& z, Vector& out) const {
  const Model& model = *problem_.model;
  const int nq = model.numConfiguration(), nd = model.numDynamic(), nu = model.numInput();
  out.resize(z.size());
  out.head(nq) = z.tail(nq);
  assignProduct(out.segment(nq, nd), A().middleRows(nq, nd), z);
  out.tail(nu).setZero();
}

void LocalModel::multiplyB(const Vector& v, Vector& out) const {
  const Model& model = *problem_.model;
  const int nq = model.numConfiguration(), nd = model.numDynamic(), nu = model.numInput();
  out.resize(model.numState());
  out.head(nq).setZero();
  assignProduct(out.segment(nq, nd), B().middleRows(nq, nd), v);
  out.tail(nu) = v;
}

void LocalModel::tabulateNewtonTerms(const DenseTrajectory& costate, double spacing, int threads, bool convexify) {
  const Model& model = *problem_.model;
  const int nx = model.numState(), nu = model.numInput();
  NewtonTable& table = newton_;
  table.times = thinnedTimes(problem_.grid, spacing);  // with both ends
  const int count = static_cast<int>(table.times.size());
  // Inputs gathered now (the trajectories' segment caches are not thread-safe).
  table.states.resize(nx, count);
  table.inputs.resize(nu, count);
  table.costates.resize(nx, count);
  for (int k = 0; k < count; ++k) {
    iterate_.x.evaluate(table.times[k], table.states.col(k));
    iterate_.u.evaluate(table.times[k], table.inputs.col(k));
    costate.evaluate(table.times[k], table.costates.col(k));
  }
  table.convexify = convexify;
  table.values.resize(nx * nx + nx * nu + (convexify ? nx * nx : 0), count);
  table.largest_addition = Vector::Zero(count);
  table.first_computed = count;
  use_convexified_ = false;
  table.threads = threads;
  table.segment = count - 2;
}

int LocalModel::newtonTermsComputed() const {
  return static_cast<int>(newton_.times.size()) - newton_.first_computed;
}

void LocalModel::computeNewtonColumnsFrom(int column) {
  NewtonTable& table = newton_;
  if (column >= table.first_computed) return;
  // Chunks of a few entries per thread (or more, for a long table).
  const int chunk = std::max(4 * table.threads, static_cast<int>(table.times.size()) / 16);
  const int from = std::max(0, std::min(column, table.first_computed - chunk));
  const int count = table.first_computed - from;
  const Model& model = *problem_.model;
  const int nx = model.numState(), nu = model.numInput();
  const bool tensions = cost_.dependsOnTensions();
  parallelFor(count, table.threads, [&](int first, int stride) {
    ModelData second(model);
    std::optional<DesiredTrajectory> desired;  // per thread: its evaluation caches
    std::optional<Cost> cost;
    if (table.convexify || tensions) {
      desired.emplace(*problem_.desired);
      cost.emplace(model, problem_.cost, *desired, problem_.end_time);
    }
    CostDerivatives d;
    Vector c;  // the cost's gradient in the tensions: their curvature's weights
    for (int k = from + first; k < from + count; k += stride) {
      if (tensions) cost->tensionGradient(table.times[k], table.states.col(k), table.inputs.col(k), c);
      computeDynamicsSecondDerivatives(model, second, table.states.col(k), table.inputs.col(k), table.costates.col(k),
                                       tensions ? &c : nullptr);
      table.values.col(k).head(nx * nx) = Eigen::Map<const Vector>(second.hess_xx.data(), nx * nx);
      table.values.col(k).segment(nx * nx, nx * nu) = Eigen::Map<const Vector>(second.hess_xu.data(), nx * nu);
      if (!table.convexify) continue;
      cost->runningDerivatives(table.times[k], table.states.col(k), table.inputs.col(k), Hessian::kFull, d);
      const Matrix so = d.lxu + second.hess_xu;
      const Eigen::LLT<Matrix> ro(d.luu);
      Matrix schur = d.lxx + second.hess_xx - so * ro.solve(so.transpose());
      schur = 0.5 * (schur + schur.transpose()).eval();
      const Eigen::SelfAdjointEigenSolver<Matrix> eigen(schur);
      const Vector lift = (-eigen.eigenvalues()).cwiseMax(0.0);
      const Matrix addition = eigen.eigenvectors() * lift.asDiagonal() * eigen.eigenvectors().transpose();
      table.values.col(k).tail(nx * nx) = Eigen::Map<const Vector>(addition.data(), nx * nx);
      table.largest_addition[k] = lift.maxCoeff();
    }
  });
  table.first_computed = from;
}

namespace {
/// Fornberg's weights: derivative m (0..2) at x0 ~ sum_j weights[m][j] y(x[j]), exact
/// for polynomials of degree < n.
void finiteDifferenceWeights(double x0, const double* x, int n, double weights[3][5]) {
  for (int m = 0; m < 3; ++m)
    for (int j = 0; j < n; ++j) weights[m][j] = 0.0;
  double c1 = 1.0, c4 = x[0] - x0;
  weights[0][0] = 1.0;
  for (int i = 1; i < n; ++i) {
    const int mn = std::min(i, 2);
    double c2 = 1.0;
    const double c5 = c4;
    c4 = x[i] - x0;
    for (int j = 0; j < i; ++j) {
      const double c3 = x[i] - x[j];
      c2 *= c3;
      if (j == i - 1) {
        for (int k = mn; k >= 1; --k) weights[k][i] = c1 * (k * weights[k - 1][i - 1] - c5 * weights[k][i - 1]) / c2;
        weights[0][i] = -c1 * c5 * weights[0][i - 1] / c2;
      }
      for (int k = mn; k >= 1; --k) weights[k][j] = (c4 * weights[k][j] - k * weights[k - 1][j]) / c3;
      weights[0][j] = c4 * weights[0][j] / c3;
    }
    c1 = c2;
  }
}
}  // namespace

void LocalModel::newtonTerms(double t, Matrix& hess_xx, Matrix& hess_xu) {
  NewtonTable& table = newton_;
  const std::vector<double>& times = table.times;
  const int count = static_cast<int>(times.size()), last = count - 2;
  if (count < 2) throw std::logic_error("newtonTerms: no table (tabulateNewtonTerms first)");
  t = std::min(std::max(t, times.front()), times.back());
  int& i = table.segment;  // times[i] <= t <= times[i + 1]
  i = std::min(std::max(i, 0), last);
  while (i > 0 && t < times[i]) --i;
  while (i < last && t > times[i + 1]) ++i;
  // Quintic Hermite on [t_i, t_i+1] from the values and the first and second time
  // derivatives at both knots, those by finite differences over five neighbouring
  // table times (fewer if the table is shorter): C2, so the Riccati pass sees a smooth
  // right-hand side, and local, so the table can be filled backward as it is used.
  const int stencil = std::min(count, 5);
  auto stencilStart = [&](int k) { return std::min(std::max(k - 2, 0), count - stencil); };
  const int first_column = stencilStart(i);
  computeNewtonColumnsFrom(first_column);
  double w[7] = {0, 0, 0, 0, 0, 0, 0};  // weights of the columns first_column ...
  const double h = times[i + 1] - times[i], s = (t - times[i]) / h;
  const double s2 = s * s, s3 = s2 * s, s4 = s3 * s, s5 = s4 * s;
  const double basis[2][3] = {{1 - 10 * s3 + 15 * s4 - 6 * s5, s - 6 * s3 + 8 * s4 - 3 * s5, 0.5 * (s2 - 3 * s3 + 3 * s4 - s5)},
                              {10 * s3 - 15 * s4 + 6 * s5, -4 * s3 + 7 * s4 - 3 * s5, 0.5 * (s3 - 2 * s4 + s5)}};
  for (int end = 0; end < 2; ++end) {
    const int k = i + end, start = stencilStart(k);
    double fd[3][5];
    finiteDifferenceWeights(times[k], times.data() + start, stencil, fd);
    w[k - first_column] += basis[end][0];
    for (int j = 0; j < stencil; ++j)
      w[start + j - first_column] += basis[end][1] * h * fd[1][j] + basis[end][2] * h * h * fd[2][j];
  }
  const int nx = problem_.model->numState(), nu = problem_.model->numInput();
  Vector& value = table.buffer;
  value.setZero(table.values.rows());
  for (int c = 0; c < 7 && first_column + c < count; ++c)
    if (w[c] != 0.0) value += w[c] * table.values.col(first_column + c);
  hess_xx = Eigen::Map<const Matrix>(value.data(), nx, nx);
  hess_xu = Eigen::Map<const Matrix>(value.data() + nx * nx, nx, nu);
  if (use_convexified_ && table.convexify)
    hess_xx += Eigen::Map<const Matrix>(value.data() + nx * nx + nx * nu, nx, nx);
}

double LocalModel::largestConvexification() const {
  const NewtonTable& table = newton_;
  return table.first_computed < static_cast<int>(table.times.size())
             ? table.largest_addition.tail(table.times.size() - table.first_computed).maxCoeff()
             : 0.0;
}

// ---------------------------------------------------------------------------
RegularizationProfile::RegularizationProfile(double t0, double t1, double length)
    : start(t0), segment(length), values(std::max(1, static_cast<int>(std::ceil((t1 - t0) / length - 1e-9))), 0.0) {}

int RegularizationProfile::segmentOf(double t) const {
  const int k = static_cast<int>(std::floor((t - start) / segment));
  return std::clamp(k, 0, static_cast<int>(values.size()) - 1);
}

double RegularizationProfile::at(double t) const {
  if (values.empty()) return 0.0;
  const double position = (t - start) / segment - 0.5;  // in segment centres
  if (position <= 0.0) return values.front();
  const int k = static_cast<int>(std::floor(position));
  if (k + 1 >= static_cast<int>(values.size())) return values.back();
  const double w = position - k;
  return (1.0 - w) * values[k] + w * values[k + 1];
}

double RegularizationProfile::largest() const {
  return values.empty() ? 0.0 : *std::max_element(values.begin(), values.end());
}

// ---------------------------------------------------------------------------
void FeedbackGain::evaluate(double t, Matrix& k) const {
  buffer_.resize(rows_ * cols_);
  packed_.evaluate(t, buffer_);
  k = Eigen::Map<const Matrix>(buffer_.data(), rows_, cols_);
}

void FeedbackGain::evaluate(double t, Matrix& k, Matrix& k_dot) const {
  packed_.evaluate(t, &buffer_, &rate_buffer_, nullptr);
  k = Eigen::Map<const Matrix>(buffer_.data(), rows_, cols_);
  k_dot = Eigen::Map<const Matrix>(rate_buffer_.data(), rows_, cols_);
}

void packSymmetric(const Matrix& p, Eigen::Ref<Vector> packed) {
  int k = 0;
  for (int j = 0; j < p.cols(); ++j)
    for (int i = 0; i <= j; ++i) packed[k++] = p(i, j);
}

void unpackSymmetric(const Eigen::Ref<const Vector>& packed, Matrix& p) {
  int k = 0;
  for (int j = 0; j < p.cols(); ++j)
    for (int i = 0; i <= j; ++i) p(i, j) = p(j, i) = packed[k++];
}

namespace {

int packedSize(int n) { return n * (n + 1) / 2; }


LqOutcome outcomeOf(const IntegrationOutcome& run, const char* what) {
  LqOutcome out;
  out.ok = run.ok();
  out.cancelled = run.status == IntegrationStatus::kCancelled;
  if (!out.ok) out.message = std::string(what) + ": " + run.message;
  return out;
}

/// A Riccati pass `integrate(settings)` by Adams steps that failed: Adams steps are bound
/// by stability, and where the linearization turns stiff (an iterate near a
/// configuration where the dynamics are singular) they shrink without end and run out
/// of budget. Then `restart` (the pass's records dropped) and the pass again by BDF with
/// the Riccati's structured Newton solver, whose steps stiffness does not shorten; `run`
/// becomes its outcome (a failure names both) and `steps` counts both passes' steps.
/// Nothing is done after a success, a cancel, or a pass that was BDF already.
void retryByBdf(const IntegratorSettings& settings, IntegrationOutcome& run, long& steps,
                const std::function<void()>& restart,
                const std::function<IntegrationOutcome(const IntegratorSettings&)>& integrate) {
  if (run.status != IntegrationStatus::kFailed || settings.stiff) return;
  IntegratorSettings stiff = settings;
  stiff.stiff = true;
  stiff.structured_newton = true;
  restart();
  const std::string adams = run.message;
  run = integrate(stiff);
  steps += run.steps;
  if (run.status == IntegrationStatus::kFailed) run.message = "by Adams steps: " + adams + "; by BDF: " + run.message;
}

/// Jacobian of a Riccati right-hand side with respect to packed P: the Lyapunov
/// operator E -> -(Acl' E + E Acl), one column per packed entry (k, l), k <= l, with
/// E = e_k e_l' + e_l e_k' (k < l) or e_k e_k'. Also (if bv is given) the affine
/// term's block E -> E bv, in the rows below. O(n^4): for small systems only.
void riccatiJacobian(const Matrix& acl, const Vector* bv, Eigen::Ref<Matrix> jac) {
  // Acl' E has only two nonzero columns: Acl' e_k in column l and Acl' e_l in column k
  // (one, for k = l); E bv = e_k bv_l + e_l bv_k. O(n^2) per column.
  const int n = static_cast<int>(acl.rows()), np = packedSize(n);
  Matrix g = Matrix::Zero(n, n), sum(n, n);
  Vector column(np);
  int col = 0;
  for (int l = 0; l < n; ++l)
    for (int k = 0; k <= l; ++k, ++col) {
      g.col(l) = acl.row(k).transpose();
      if (k != l) g.col(k) = acl.row(l).transpose();
      sum = g + g.transpose();
      packSymmetric(-sum, column);
      jac.col(col).head(np) = column;
      if (bv) {
        auto affine = jac.col(col).segment(np, n);
        affine.setZero();
        affine[k] += (*bv)[l];
        if (k != l) affine[l] += (*bv)[k];
      }
      g.col(l).setZero();
      g.col(k).setZero();
    }
}

/// BDF's Newton systems (I - gamma J) x = b of a Riccati pass whose state is packed P,
/// optionally followed by an affine term r (IntegratorSettings::structured_newton): with
/// riccatiJacobian's blocks, J(E, e) = (-(Acl' E + E Acl), E bv - Acl' e), the P part
/// is the Lyapunov equation Xg' X + X Xg = B (Xg = I/2 + gamma Acl) and the r part
/// (I + gamma Acl') x_r = b_r + gamma X bv: O(n^3) from one Schur decomposition of Acl.
class RiccatiNewtonSystems {
 public:
  bool setup(const Matrix& acl, const Vector* bv) {
    has_affine_ = bv != nullptr;
    if (bv) bv_ = *bv;
    return solver_.factor(acl);
  }
  bool solve(double gamma, Vector& b) {
    const int n = solver_.size(), np = packedSize(n);
    unpackSymmetric(b.head(np), x_);
    if (!solver_.solveLyapunov(gamma, x_)) return false;
    packSymmetric(x_, b.head(np));
    if (!has_affine_) return true;
    r_ = b.tail(n);
    r_.noalias() += gamma * (x_ * bv_);
    if (!solver_.solveShiftedTranspose(gamma, r_)) return false;
    b.tail(n) = r_;
    return true;
  }

 private:
  LyapunovNewtonSolver solver_;
  bool has_affine_ = false;
  Vector bv_, r_;
  Matrix x_;
};

/// Buffers of packedRiccatiRate's blocked path (kept by its caller: no allocation per
/// right-hand side once sized).
struct RiccatiRateWorkspace {
  Matrix scaled, product;  // W G (m x n), G' W G (n x n)
};

/// The Riccati rate P' = G' W G - A'P - (A'P)' - Q in packed order (upper triangle,
/// column by column), from ap = A'P, the gain-like G (m x n) and the diagonal W (m).
/// Small ones in one pass without full matrices (for the arm their products and sums
/// cost more than the arithmetic: -2.6 % of its instructions); large ones (the puppet's
/// 80 x 80) with G' W G from Eigen's blocked product (the single pass took its 1.0-1.5 s
/// window to 7.68 G instructions, the blocked product to 6.55 G).
void packedRiccatiRate(const Matrix& ap, const Matrix& g, const Eigen::Ref<const Vector>& w, const Matrix& q,
                       RiccatiRateWorkspace& workspace, double* packed) {
  const int n = static_cast<int>(ap.rows()), m = static_cast<int>(g.rows());
  if (static_cast<long>(n) * n * m > kSmallProduct) {
    workspace.scaled.noalias() = w.asDiagonal() * g;
    workspace.product.noalias() = g.transpose() * workspace.scaled;
    for (int j = 0; j < n; ++j)
      for (int i = 0; i <= j; ++i) *packed++ = workspace.product(i, j) - ap(i, j) - ap(j, i) - q(i, j);
    return;
  }
  for (int j = 0; j < n; ++j) {
    const double* g_j = g.data() + static_cast<long>(j) * m;
    for (int i = 0; i <= j; ++i) {
      const double* g_i = g.data() + static_cast<long>(i) * m;
      double sum = -ap(i, j) - ap(j, i) - q(i, j);
      for (int c = 0; c < m; ++c) sum += g_i[c] * w[c] * g_j[c];
      *packed++ = sum;
    }
  }
}

// -Pr' = A'Pr + Pr A - Pr B Rr^-1 B' Pr + Qr
class RegulatorRiccati : public OdeSystem {
 public:
  RegulatorRiccati(LocalModel& local, const SolverOptions& o)
      : gains_(local.problem().model->numInput() * local.problem().model->numState()),
        local_(local), n_(local.problem().model->numState()), p_(n_, n_), spacing_(o.regulator_gain_spacing) {
    const CostWeights& w = local.problem().regulator;
    q_ = (w.state * o.regulator_state_scale).asDiagonal();
    r_inv_ = (w.input * o.regulator_input_scale).cwiseInverse();
  }
  int dimension() const override { return packedSize(n_); }
  bool rhs(double t, const Vector& y, Vector& ydot) override {
    local_.at(t);
    unpackSymmetric(y, p_);
    local_.multiplyATranspose(p_, ap_);
    local_.multiplyBTranspose(p_, bp_);
    ydot.resize(dimension());
    packedRiccatiRate(ap_, bp_, r_inv_, q_, rate_workspace_, ydot.data());  // Pr B Rr^-1 B' Pr = (B'Pr)' Rr^-1 (B'Pr)
    return true;
  }
  bool hasJacobian() const override { return true; }
  bool jacobian(double t, const Vector& y, Eigen::Ref<Matrix> jac) override {
    gainAt(t, y);
    riccatiJacobian(local_.A() - local_.B() * rbp_, nullptr, jac);
    return true;
  }
  bool hasNewtonSolver() const override { return true; }
  bool setupNewton(double t, const Vector& y) override {
    gainAt(t, y);
    return newton_.setup(local_.A() - local_.B() * rbp_, nullptr);
  }
  bool solveNewton(double gamma, Vector& b) override { return newton_.solve(gamma, b); }
  void onStep(double t, const Vector& y, bool) override {
    // Gains at T, t0, and the step ends at least spacing_ apart or where the gain moved
    // by more than 1 % of its largest entry since the last one kept (a terminal boundary
    // layer, with no lead time; a stiff stretch).
    const MorphProblem& pb = local_.problem();
    if (t > pb.end_time) return;
    gainAt(t, y);
    const bool near = last_kept_ - t < spacing_ && t > pb.start_time;
    if (near && (rbp_ - kept_gain_).lpNorm<Eigen::Infinity>() <= 0.01 * kept_gain_.lpNorm<Eigen::Infinity>()) return;
    gains_.add(t, Eigen::Map<const Vector>(rbp_.data(), rbp_.size()));
    last_kept_ = t;
    if (spacing_ > 0.0) kept_gain_ = rbp_;  // (with no spacing every step end is kept)
  }
  /// Starts the record again (a pass restarted from T).
  void restartRecord() {
    gains_ = SplineBuilder(local_.problem().model->numInput() * n_);
    last_kept_ = std::numeric_limits<double>::infinity();
  }
  SplineBuilder gains_;

 private:
  /// The gain Kr = Rr^-1 B' Pr at (t, packed Pr) into rbp_ (local's linearization at t).
  void gainAt(double t, const Vector& y) {
    local_.at(t);
    unpackSymmetric(y, p_);
    local_.multiplyBTranspose(p_, bp_);
    rbp_.noalias() = r_inv_.asDiagonal() * bp_;
  }
  LocalModel& local_;
  int n_;
  Matrix q_, p_, ap_, bp_, rbp_, kept_gain_;
  Vector r_inv_;
  RiccatiRateWorkspace rate_workspace_;
  RiccatiNewtonSystems newton_;
  double spacing_;  // SolverOptions::regulator_gain_spacing
  double last_kept_ = std::numeric_limits<double>::infinity();  // the record's last time
};

// -q' = (A - B K)' q + a - K' b
class ProjectedCostate : public OdeSystem {
 public:
  ProjectedCostate(LocalModel& local, const FeedbackGain* gain) : local_(local), gain_(gain) {}
  int dimension() const override { return local_.problem().model->numState(); }
  bool rhs(double t, const Vector& y, Vector& ydot) override {
    local_.at(t);
    local_.multiplyATranspose(y, aq_);
    ydot = -aq_ - local_.a;
    if (!gain_) return true;
    gain_->evaluate(t, k_);
    local_.multiplyBTranspose(y, bq_);
    bq_ += local_.b;
    ydot.noalias() += k_.transpose() * bq_;
    return true;
  }
  bool hasJacobian() const override { return true; }
  bool jacobian(double t, const Vector&, Eigen::Ref<Matrix> jac) override {
    local_.at(t);
    if (!gain_) {
      jac = -local_.A().transpose();
      return true;
    }
    gain_->evaluate(t, k_);
    jac = -(local_.A() - local_.B() * k_).transpose();
    return true;
  }

 private:
  LocalModel& local_;
  const FeedbackGain* gain_;
  Matrix k_, aq_, bq_;
};

/// The descent LQ weights at t: Qo = l_xx (+ Newton term), So = l_xu (+ Newton term),
/// Ro = l_uu; and the optimal gain and offset from the Riccati state (P, r):
///   Ko = Ro^-1 (B'P + So'),  vo = Ro^-1 (B' r + b).
/// A cost whose Hessian is constant and diagonal (the tracking terms) gives constant
/// Qo, Ro (So = 0 but for the Newton term), read once; any other cost is asked for its
/// Hessians at every time (Gauss-Newton for steepest descent, full for Newton), and Ro
/// may then be any positive definite matrix.
class DescentWeights {
 public:
  DescentWeights(LocalModel& local, bool newton, bool identity, const RegularizationProfile* regularization = nullptr)
      : local_(local), newton_(newton), identity_(identity), profile_(regularization) {
    const MorphProblem& pb = local.problem();
    Cost& cost = local.cost();
    n_ = pb.model->numState();
    const int m = pb.model->numInput();
    constant_ = identity || cost.constantHessian();
    kind_ = newton ? Hessian::kFull : Hessian::kGaussNewton;
    if (constant_) {
      q_cost_ = identity ? Matrix::Identity(n_, n_) : Matrix(cost.stateHessianDiagonal().asDiagonal());
      ro_base_ = identity ? Vector::Ones(m) : Vector(cost.inputHessianDiagonal());
      ro_inv_ = ro_base_.cwiseInverse();
      ro_diagonal_ = ro_inv_.cwiseInverse();
    }
    refreshTerminal();
    s_ = Matrix::Zero(n_, m);
    qo_ = q_cost_;
    p_.resize(n_, n_);
  }
  /// Po: the terminal Hessian; the regularized model's Gauss-Newton part plus
  /// rho(T) = 1 / (1 + mu(T)) times the rest.
  void refreshTerminal() {
    const MorphProblem& pb = local_.problem();
    Cost& cost = local_.cost();
    const double rho = profile_ ? 1.0 / (1.0 + profile_->at(pb.end_time)) : 1.0;
    if (constant_) {
      terminal_ = identity_ ? Matrix::Identity(n_, n_) : Matrix(cost.terminalHessianDiagonal().asDiagonal());
    } else {
      local_.at(pb.end_time);
      terminal_ = cost.terminalHessian(local_.x, kind_);
      if (rho < 1.0) {
        const Matrix gauss_newton = cost.terminalHessian(local_.x, Hessian::kGaussNewton);
        terminal_ = gauss_newton + rho * (terminal_ - gauss_newton);
      }
    }
  }
  int packed() const { return packedSize(n_); }
  /// Linearization and weights at t (local's A(), B(), a, b are then at t). The
  /// regularized Newton model is the Gauss-Newton one plus rho(t) = 1 / (1 + mu(t))
  /// times the rest (the cost's residual curvature and the dynamics' Newton terms):
  /// mu(t) times the Gauss-Newton Hessian added to Newton's, divided by 1 + mu(t), so
  /// that the direction keeps its length as mu grows (it tends to the steepest one).
  void at(double t) {
    local_.at(t);
    if (t == weights_time_) return;
    const double rho = profile_ ? 1.0 / (1.0 + profile_->at(t)) : 1.0;
    if (!constant_) {
      const CostDerivatives& d = local_.costDerivatives(kind_);
      qo_ = d.lxx;
      s_ = d.lxu;
      ro_ = d.luu;
      if (rho < 1.0) {
        const CostDerivatives& gn = local_.costDerivatives(Hessian::kGaussNewton);
        qo_ = gn.lxx + rho * (qo_ - gn.lxx);
        s_ = gn.lxu + rho * (s_ - gn.lxu);
        ro_ = gn.luu + rho * (ro_ - gn.luu);
      }
      ro_llt_.compute(ro_);
      if (ro_llt_.info() != Eigen::Success)
        throw MorphError("the cost's input Hessian is not positive definite at t = " + std::to_string(t));
    }
    if (newton_) {
      local_.newtonTerms(t, hxx_, hxu_);
      if (constant_) {
        qo_ = q_cost_ + (rho < 1.0 ? Matrix(rho * hxx_) : hxx_);
        s_ = rho < 1.0 ? Matrix(rho * hxu_) : hxu_;
      } else {
        qo_ += rho * hxx_;
        s_ += rho * hxu_;
      }
    }
    weights_time_ = t;
  }
  /// Ko and vo at the current time from the Riccati state y = (packed P, r).
  void gains(const Eigen::Ref<const Vector>& y, Matrix& ko, Vector& vo) {
    unpackSymmetric(y.head(packed()), p_);
    local_.multiplyBTranspose(p_, bp_);
    local_.multiplyBTranspose(y.tail(n_), br_);
    const int m = static_cast<int>(bp_.rows());
    ko.resize(m, n_);
    vo.resize(m);
    if (!constant_) {
      ko = ro_llt_.solve(bp_ + s_.transpose());
      vo = ro_llt_.solve(br_.col(0) + local_.b);
      return;
    }
    for (int j = 0; j < n_; ++j)  // plain loops: at the arm's 2 x 8 the expressions' set-up dominated
      for (int i = 0; i < m; ++i) ko(i, j) = ro_inv_[i] * (bp_(i, j) + s_(j, i));
    for (int i = 0; i < m; ++i) vo[i] = ro_inv_[i] * (br_(i, 0) + local_.b[i]);
  }
  /// Ro v.
  void multiplyRo(const Vector& v, Vector& out) const {
    if (constant_) out.noalias() = ro_diagonal_.asDiagonal() * v;
    else out.noalias() = ro_ * v;
  }
  /// Ro^-1 v.
  void solveRo(const Vector& v, Vector& out) const {
    if (constant_) out = v.cwiseQuotient(ro_diagonal_);
    else out = ro_llt_.solve(v);
  }
  /// The Riccati rate -(A'P + PA - Ko' Ro Ko + Qo) in packed order, from ap = A'P.
  void riccatiRate(const Matrix& ap, const Matrix& ko, double* packed) {
    if (constant_) {
      packedRiccatiRate(ap, ko, ro_diagonal_, qo_, rate_workspace_, packed);
      return;
    }
    rate_workspace_.scaled.noalias() = ro_ * ko;
    rate_workspace_.product.noalias() = ko.transpose() * rate_workspace_.scaled;
    for (int j = 0; j < n_; ++j)
      for (int i = 0; i <= j; ++i) *packed++ = rate_workspace_.product(i, j) - ap(i, j) - ap(j, i) - qo_(i, j);
  }
  LocalModel& local() { return local_; }
  const Matrix& p() const { return p_; }
  const Matrix& terminal() const { return terminal_; }
  /// Forgets the weights' time (the regularization profile changed).
  void reset() { weights_time_ = std::numeric_limits<double>::quiet_NaN(); }

 private:
  LocalModel& local_;
  bool newton_, identity_, constant_ = false;
  const RegularizationProfile* profile_;  // Newton's regularization mu(t), or none
  Hessian kind_;
  int n_;
  double weights_time_ = std::numeric_limits<double>::quiet_NaN();  // time of qo_, s_ (and ro_)
  Matrix q_cost_, qo_, s_, hxx_, hxu_, p_, terminal_, bp_, br_, ro_;
  Vector ro_base_, ro_inv_, ro_diagonal_;
  Eigen::LLT<Matrix> ro_llt_;
  RiccatiRateWorkspace rate_workspace_;
};

/// The descent gains' record: (vec Ko, vo), nu (nx + 1) channels.
int gainChannels(const LocalModel& local) {
  return local.problem().model->numInput() * (local.problem().model->numState() + 1);
}
void addGains(SplineBuilder& record, double t, const Matrix& ko, const Vector& vo) {
  thread_local Vector sample;
  sample.resize(ko.size() + vo.size());
  sample.head(ko.size()) = Eigen::Map<const Vector>(ko.data(), ko.size());
  sample.tail(vo.size()) = vo;
  record.add(t, sample);
}

// -P' = A'P + PA - (PB + So) Ro^-1 (B'P + So') + Qo,  -r' = (A - B Ko)' r + a - Ko' b.
// Records what the forward pass needs, (Ko, vo), at every step, for a C2 cubic spline
// through them: the forward pass then evaluates a spline of nu (nx + 1) channels per
// right-hand side instead of (P, r), the Newton terms and the gain products (the arm: a
// third of its descent time), and its BDF steps see a smooth right-hand side (a linear
// record took the arm's forward passes 34 % more instructions).
class DescentRiccati : public OdeSystem {
 public:
  explicit DescentRiccati(DescentWeights& weights)
      : gains(gainChannels(weights.local())), w_(weights), n_(weights.local().problem().model->numState()) {}
  void onStep(double t, const Vector& y, bool) override {
    w_.at(t);
    w_.gains(y, ko_, vo_);
    addGains(gains, t, ko_, vo_);
    if (segment_tops_) {
      // Passing the top of segment j (backward): the step end before is its checkpoint.
      for (size_t j = 0; j < segment_tops_->size(); ++j)
        if ((*segment_tops_)[j] > t && (*segment_tops_)[j] <= previous_t_ && !checkpoints[j].second.size())
          checkpoints[j] = {previous_t_, previous_y_};
      previous_t_ = t;
      previous_y_ = y;
    }
  }
  /// Keeps a restart point per segment: the last step end at or above each of `tops`.
  void keepCheckpoints(const std::vector<double>* tops, double start, const Vector& y_start) {
    segment_tops_ = tops;
    checkpoints.assign(tops ? tops->size() : 0, {0.0, Vector()});
    previous_t_ = start;
    previous_y_ = y_start;
  }
  /// Forgets the checkpoints below t and restarts the record from (t, y).
  void resumeFrom(double t, const Vector& y) {
    for (size_t j = 0; j < checkpoints.size(); ++j)
      if (checkpoints[j].second.size() && checkpoints[j].first < t) checkpoints[j].second.resize(0);
    previous_t_ = t;
    previous_y_ = y;
  }
  /// (vec Ko, vo) at the pass's step ends.
  SplineBuilder gains;
  /// Per segment (keepCheckpoints): (time, state) of the last step end at or above its top.
  std::vector<std::pair<double, Vector>> checkpoints;
  int dimension() const override { return w_.packed() + n_; }
  bool rhs(double t, const Vector& y, Vector& ydot) override {
    w_.at(t);
    w_.gains(y, ko_, vo_);
    const LocalModel& l = w_.local();
    l.multiplyATranspose(w_.p(), ap_);
    ydot.resize(dimension());
    w_.riccatiRate(ap_, ko_, ydot.data());  // (PB + So) Ro^-1 (..)' = Ko' Ro Ko
    // -r' = A'r + a - Ko' Ro vo   (Ro vo = B'r + b)
    l.multiplyATranspose(y.tail(n_), ar_);
    w_.multiplyRo(vo_, rvo_);
    ydot.tail(n_) = -ar_ - l.a;
    ydot.tail(n_).noalias() += ko_.transpose().lazyProduct(rvo_);
    return true;
  }
  bool hasJacobian() const override { return true; }
  bool jacobian(double t, const Vector& y, Eigen::Ref<Matrix> jac) override {
    w_.at(t);
    w_.gains(y, ko_, vo_);
    const LocalModel& l = w_.local();
    const Matrix acl = l.A() - l.B() * ko_;
    const Vector bv = l.B() * vo_;
    riccatiJacobian(acl, &bv, jac);
    jac.rightCols(n_).setZero();
    jac.bottomRightCorner(n_, n_) = -acl.transpose();
    return true;
  }
  bool hasNewtonSolver() const override { return true; }
  bool setupNewton(double t, const Vector& y) override {
    w_.at(t);
    w_.gains(y, ko_, vo_);
    const LocalModel& l = w_.local();
    const Vector bv = l.B() * vo_;
    return newton_.setup(l.A() - l.B() * ko_, &bv);
  }
  bool solveNewton(double gamma, Vector& b) override { return newton_.solve(gamma, b); }

 private:
  DescentWeights& w_;
  int n_;
  Matrix ko_, ap_, ar_;
  Vector vo_, rvo_;
  const std::vector<double>* segment_tops_ = nullptr;
  double previous_t_ = 0.0;
  Vector previous_y_;
  RiccatiNewtonSystems newton_;
};

// -r' = (A - B Ko)' r + a - Ko' b with Ko given (an earlier Riccati's gain), and
// vo = Ro^-1 (B' r + b): the affine term of a direction with a kept gain. Records
// (Ko, vo) at every step end like DescentRiccati, for the forward pass.
class DescentAffineTerm : public OdeSystem {
 public:
  DescentAffineTerm(DescentWeights& weights, const CubicSpline& kept)
      : gains(gainChannels(weights.local())), w_(weights), kept_(kept),
        nx_(weights.local().problem().model->numState()), nu_(weights.local().problem().model->numInput()) {}
  int dimension() const override { return nx_; }
  bool rhs(double t, const Vector& r, Vector& rdot) override {
    gainsAt(t, r);
    const LocalModel& l = w_.local();
    l.multiplyATranspose(r, ar_);
    rdot = -ar_ - l.a;
    w_.multiplyRo(vo_, rvo_);  // B'r + b, as in DescentRiccati::rhs
    rdot.noalias() += ko_.transpose() * rvo_;
    return true;
  }
  bool hasJacobian() const override { return true; }
  bool jacobian(double t, const Vector& r, Eigen::Ref<Matrix> jac) override {
    gainsAt(t, r);
    const LocalModel& l = w_.local();
    jac = -(l.A() - l.B() * ko_).transpose();
    return true;
  }
  void onStep(double t, const Vector& r, bool) override {
    gainsAt(t, r);
    addGains(gains, t, ko_, vo_);
  }
  /// (vec Ko, vo) at the pass's step ends.
  SplineBuilder gains;

 private:
  /// Ko at t from the kept spline, vo = Ro^-1 (B'r + b) (local's linearization then at t).
  void gainsAt(double t, const Vector& r) {
    LocalModel& l = w_.local();
    w_.at(t);
    kept_.evaluate(t, &packed_, nullptr, nullptr);
    ko_ = Eigen::Map<const Matrix>(packed_.data(), nu_, nx_);
    l.multiplyBTranspose(r, br_);
    w_.solveRo(br_.col(0) + l.b, vo_);
  }
  DescentWeights& w_;
  const CubicSpline& kept_;
  int nx_, nu_;
  Vector packed_, vo_, rvo_;
  Matrix ko_, ar_, br_;
};

// z' = A z + B v, v = -Ko z - vo with (Ko, vo) the Riccati pass's spline;
// quadrature a'z + b'v. Records v and its rate at every step.
class DescentState : public OdeSystem {
 public:
  DescentState(LocalModel& local, const CubicSpline& gains)
      : v_out(local.problem().model->numInput()), local_(local), gains_(gains),
        nx_(local.problem().model->numState()), nu_(local.problem().model->numInput()),
        ko_(nu_, nx_), ko_rate_(nu_, nx_) {}
  int dimension() const override { return nx_; }
  bool rhs(double t, const Vector& z, Vector& zdot) override {
    inputAt(t, z);
    local_.multiplyA(z, zdot);
    local_.multiplyB(v_, bv_);
    zdot += bv_;
    return true;
  }
  bool hasJacobian() const override { return true; }
  bool jacobian(double t, const Vector& z, Eigen::Ref<Matrix> jac) override {
    inputAt(t, z);
    jac = local_.A() - local_.B() * ko_;
    return true;
  }
  int quadratureDimension() const override { return 1; }
  bool quadrature(double t, const Vector& z, Vector& integrand) override {
    inputAt(t, z);
    integrand.resize(1);
    integrand[0] = local_.a.dot(z) + local_.b.dot(v_);
    return true;
  }
  void onStep(double t, const Vector& z, bool) override { recordInput(t, z, nullptr); }
  void onRecordedStep(double t, const Vector& z, const Eigen::Ref<const Vector>& z_dot, bool) override {
    recordInput(t, z, &z_dot);
  }
  DenseTrajectory v_out;

 private:
  /// v and v' = -Ko' z - Ko z' - vo' at t, the gains' rates from their spline; z' from
  /// the record (else from the right-hand side).
  void recordInput(double t, const Vector& z, const Eigen::Ref<const Vector>* z_dot) {
    local_.at(t);
    gains_.evaluate(t, &packed_, &packed_rate_, nullptr);
    unpack();
    ko_rate_ = Eigen::Map<const Matrix>(packed_rate_.data(), nu_, nx_);
    cached_time_ = t;
    v_ = -packed_.tail(nu_);
    v_.noalias() -= ko_.lazyProduct(z);
    if (z_dot)
      z_dot_ = *z_dot;
    else
      rhs(t, z, z_dot_);  // the gains at t are cached
    v_rate_ = -packed_rate_.tail(nu_);
    v_rate_.noalias() -= ko_rate_.lazyProduct(z);
    v_rate_.noalias() -= ko_.lazyProduct(z_dot_);
    v_out.append(t, v_, v_rate_);
  }
  /// Sets v = -Ko z - vo at t (and local's linearization at t); rhs, Jacobian and
  /// quadrature at one time share the gains.
  void inputAt(double t, const Vector& z) {
    if (t != cached_time_) {
      local_.at(t);
      gains_.evaluate(t, &packed_, nullptr, nullptr);
      unpack();
      cached_time_ = t;
    }
    v_ = -packed_.tail(nu_);
    v_.noalias() -= ko_.lazyProduct(z);
  }
  void unpack() { ko_ = Eigen::Map<const Matrix>(packed_.data(), nu_, nx_); }

  LocalModel& local_;
  const CubicSpline& gains_;
  int nx_, nu_;
  Vector packed_, packed_rate_, v_, bv_, v_rate_, z_dot_;
  Matrix ko_, ko_rate_;
  double cached_time_ = std::numeric_limits<double>::quiet_NaN();
};

}  // namespace

LqOutcome solveRegulator(LocalModel& local, const SolverOptions& options, CvodesIntegrator& integrator,
                         FeedbackGain& gain, const std::atomic<bool>* cancel) {
  const MorphProblem& pb = local.problem();
  const int n = pb.model->numState();
  RegulatorRiccati system(local, options);
  Matrix p_end = (pb.regulator.terminal * options.regulator_state_scale).asDiagonal();
  Vector y_end(packedSize(n));
  packSymmetric(p_end, y_end);
  // Start past T with the dynamics frozen at T, so Pr arrives at T near its stationary
  // value: Kr then has no terminal boundary layer that the grid could not resolve.
  // The gain is kept at the step ends, and at T (the one grid time asked for), as a C2
  // spline (the regulator's steps are longer than the grid's spacing).
  IntegratorSettings settings = options.regulator_integration;
  settings.report_every_step = true;
  const auto integrate = [&](const IntegratorSettings& with) {
    return integrator.integrate(system, pb.end_time + options.regulator_lead_time, pb.start_time, y_end,
                                {pb.end_time}, with, nullptr, cancel);
  };
  IntegrationOutcome run = integrate(settings);
  long steps = run.steps;
  retryByBdf(settings, run, steps, [&] { system.restartRecord(); }, integrate);
  LqOutcome out = outcomeOf(run, "regulator Riccati");
  out.riccati_steps = steps;
  if (!out.ok) return out;
  gain = FeedbackGain(pb.model->numInput(), n, system.gains_.build());
  return out;
}

LqOutcome solveCostate(LocalModel& local, const FeedbackGain* regulator, const SolverOptions& options,
                       CvodesIntegrator& integrator, DenseTrajectory& costate, const std::atomic<bool>* cancel) {
  const MorphProblem& pb = local.problem();
  ProjectedCostate system(local, regulator);
  local.at(pb.end_time);
  const Vector q_end = local.cost().terminalGradient(local.x);
  // Kept at every step end (no grid times: the Newton table reads it at its own times).
  IntegratorSettings settings = options.riccati_integration;
  settings.report_every_step = true;
  const IntegrationOutcome run = integrator.integrate(system, pb.end_time, pb.start_time, q_end, {}, settings, &costate, cancel);
  return outcomeOf(run, "costate");
}

namespace {
/// The forward pass of a descent solve with the gains (Ko, vo) of its backward pass:
/// z, v and Dh . zeta = int a'z + b'v + r1' z(T). `backward` is the backward pass's outcome.
LqOutcome solveDirection(LocalModel& local, const CubicSpline& gains, const SolverOptions& options,
                         CvodesIntegrator& integrator, DescentDirection& direction, const std::atomic<bool>* cancel,
                         const Vector& r_end, const LqOutcome& backward) {
  const MorphProblem& pb = local.problem();
  DescentState state(local, gains);
  const IntegrationOutcome run = integrator.integrate(state, pb.start_time, pb.end_time, Vector::Zero(pb.model->numState()),
                                                      pb.grid, options.direction_integration, &direction.z, cancel);
  LqOutcome out = outcomeOf(run, "descent direction");
  out.riccati_steps = backward.riccati_steps;
  if (!out.ok) return out;
  direction.v = std::move(state.v_out);
  direction.descent = run.quadrature[0] + r_end.dot(run.final_state);
  return out;
}
}  // namespace

LqOutcome solveDescent(LocalModel& local, bool newton, const SolverOptions& options, CvodesIntegrator& integrator,
                       DescentDirection& direction, const std::atomic<bool>* cancel, long max_riccati_steps,
                       CubicSpline* gains, RegularizationProfile* regularization, int retries,
                       double first_regularization, std::string* note) {
  const MorphProblem& pb = local.problem();
  const int n = pb.model->numState();
  local.at(pb.end_time);
  const Vector r_end = local.cost().terminalGradient(local.x);
  RegularizationProfile* profile = newton ? regularization : nullptr;
  DescentWeights weights(local, newton, !newton && options.steepest_metric == "identity", profile);
  // Backward: Riccati and affine term; the gains (Ko, vo) kept at every step end (the
  // terminal boundary layer is resolved by the integrator's steps; no grid times but
  // the profile's segment ends, where the state is kept for a restart).
  DescentRiccati riccati(weights);
  Vector y_end(riccati.dimension());
  packSymmetric(weights.terminal(), y_end.head(packedSize(n)));
  y_end.tail(n) = r_end;
  IntegratorSettings settings = options.riccati_integration;
  settings.blow_up_bound = options.riccati_bound;
  if (newton && options.newton_riccati_structured) {
    settings.stiff = true;
    settings.structured_newton = true;
  }
  if (max_riccati_steps > 0) {
    settings.max_steps = max_riccati_steps;
    settings.prorated_budget_floor = options.newton_riccati_budget_floor;
  }
  settings.report_every_step = true;
  std::vector<double> tops;  // the profile's segments' upper ends
  if (profile && retries > 0) {
    for (size_t k = 0; k < profile->values.size(); ++k) tops.push_back(profile->start + (k + 1) * profile->segment);
    riccati.keepCheckpoints(&tops, pb.end_time, y_end);
  }
  double from = pb.end_time;
  Vector y_from = y_end;
  long steps = 0;
  IntegrationOutcome run;
  for (int attempt = 0;; ++attempt) {
    IntegratorSettings here = settings;
    if (max_riccati_steps > 0)  // the budget in proportion to what is left to cover
      here.max_steps = std::max<long>(1, static_cast<long>(max_riccati_steps * (from - pb.start_time) /
                                                           (pb.end_time - pb.start_time)));
    run = integrator.integrate(riccati, from, pb.start_time, y_from, {}, here, nullptr, cancel);
    steps += run.steps;
    if (run.ok() || run.status == IntegrationStatus::kCancelled || attempt >= retries || !profile) break;
    // Raise mu where it escaped (segment k) and on the segment after it, whose
    // curvature the pass had integrated on its way there; resume above them (above
    // the next one's top: mu is linear between segment centres).
    const int nseg = static_cast<int>(profile->values.size());
    const int k = profile->segmentOf(run.time_reached);
    const int last = std::min(k + 1, nseg - 1);
    for (int j = k; j <= last; ++j) profile->values[j] = profile->values[j] > 0.0 ? 10.0 * profile->values[j] : first_regularization;
    if (note) {
      char text[400];
      std::snprintf(text, sizeof text, "%sNewton Riccati (%s): regularized over %.4g to %.4g s",
                    note->empty() ? "" : "; ", run.message.c_str(), profile->start + k * profile->segment,
                    std::min(pb.end_time, profile->start + (last + 1) * profile->segment));
      *note += text;
    }
    from = pb.end_time;
    y_from = y_end;
    if (last + 1 < nseg && riccati.checkpoints[last + 1].second.size()) {
      from = riccati.checkpoints[last + 1].first;
      y_from = riccati.checkpoints[last + 1].second;
    } else {  // from T, with mu(T) (and so Po) changed
      weights.refreshTerminal();
      packSymmetric(weights.terminal(), y_end.head(packedSize(n)));
      y_from = y_end;
    }
    riccati.resumeFrom(from, y_from);
    riccati.gains.dropLastBelow(from - 1e-12);
    weights.reset();
  }
  // A steepest direction's Adams pass that ran out of budget on a stiff linearization.
  // (Newton's keeps its failure: a Riccati that stiffens on its way to a conjugate point
  // is how an indefinite model shows.)
  if (!newton)
    retryByBdf(
        settings, run, steps,
        [&] {
          riccati.resumeFrom(pb.end_time, y_end);
          riccati.gains.dropLastBelow(pb.end_time - 1e-12);
          weights.reset();
        },
        [&](const IntegratorSettings& with) {
          return integrator.integrate(riccati, pb.end_time, pb.start_time, y_end, {}, with, nullptr, cancel);
        });
  LqOutcome out = outcomeOf(run, newton ? "Newton descent Riccati" : "descent Riccati");
  out.riccati_steps = steps;
  out.failed_at = run.time_reached;
  if (!out.ok) return out;
  CubicSpline own_gains;
  CubicSpline& spline = gains ? *gains : own_gains;
  spline = riccati.gains.build();
  return solveDirection(local, spline, options, integrator, direction, cancel, r_end, out);
}

double descentDerivative(LocalModel& local, const DenseTrajectory& z, const DenseTrajectory& v) {
  const MorphProblem& pb = local.problem();
  const std::vector<double>& grid = pb.grid;
  Vector zt(pb.model->numState()), vt(pb.model->numInput());
  auto integrand = [&](double t) {
    local.at(t);
    z.evaluate(t, zt);
    v.evaluate(t, vt);
    return local.a.dot(zt) + local.b.dot(vt);
  };
  double sum = 0.0, left = integrand(grid.front());
  for (size_t i = 0; i + 1 < grid.size(); ++i) {
    const double h = grid[i + 1] - grid[i];
    const double middle = integrand(grid[i] + 0.5 * h), right = integrand(grid[i + 1]);
    sum += h / 6.0 * (left + 4.0 * middle + right);
    left = right;
  }
  local.at(pb.end_time);
  z.evaluate(pb.end_time, zt);
  return sum + local.cost().terminalGradient(local.x).dot(zt);
}

LqOutcome solveDescentWithGain(LocalModel& local, const CubicSpline& gains, const SolverOptions& options,
                               CvodesIntegrator& integrator, DescentDirection& direction,
                               const std::atomic<bool>* cancel) {
  const MorphProblem& pb = local.problem();
  local.at(pb.end_time);
  const Vector r_end = local.cost().terminalGradient(local.x);
  DescentWeights weights(local, false, false);
  DescentAffineTerm affine(weights, gains);
  IntegratorSettings settings = options.riccati_integration;
  settings.report_every_step = true;
  const IntegrationOutcome run = integrator.integrate(affine, pb.end_time, pb.start_time, r_end, {}, settings, nullptr, cancel);
  LqOutcome out = outcomeOf(run, "kept-gain affine term");
  if (!out.ok) return out;
  return solveDirection(local, affine.gains.build(), options, integrator, direction, cancel, r_end, out);
}

}  // namespace marionette_morph
