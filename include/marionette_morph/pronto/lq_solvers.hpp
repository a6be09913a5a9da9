// The linear-quadratic pieces of one PRONTO iteration about an admissible iterate
// (see doc/method.md and shared/notes/pronto.md for the equations):
//   - the regulator Riccati, whose gain Kr(t) defines the projection operator;
//   - the costate of the projected system (for the Newton terms);
//   - the descent Riccati and its affine term, and the forward descent direction
//     zeta = (z, v) with Dh . zeta.
// Riccati and costate equations run backward from T, the direction forward from t0,
// all with CVODES on the problem's knot grid.
#pragma once

#include <atomic>
#include <functional>
#include <optional>

#include "marionette_morph/integration/ode.hpp"
#include "marionette_morph/pronto/options.hpp"
#include "marionette_morph/pronto/problem.hpp"

namespace marionette_morph {

/// Runs work(first, stride) on `threads` threads (first = 0 .. threads-1, each taking
/// the items first, first + stride, ... of `count`); rethrows a worker's exception.
void parallelFor(int count, int threads, const std::function<void(int first, int stride)>& work);

/// Linearization of the dynamics and of the cost along an iterate, at any time.
/// A and B are computed exactly at the iterate's knots (at least `spacing` apart, and
/// at every grid time) and interpolated by a cubic spline in between; only their
/// acceleration rows vary, the rest is structural. The cost gradient a, b and the cost
/// Hessians are exact.
/// Optional Newton terms: the Hessians of costate' f, tabulated on the problem grid.
class LocalModel {
 public:
  /// Linearizes along `iterate` on `threads` threads, at knots about `spacing` (s) apart
  /// (the solver's default unless given: SolverOptions::linearization_spacing).
  LocalModel(const MorphProblem& problem, const TrajectoryPair& iterate, int threads = 1,
             double spacing = kDefaultLinearizationSpacing);
  /// The same linearization, bound to copies of its problem and iterate (for use on
  /// another thread: evaluation caches are per object).
  LocalModel(const LocalModel& other, const MorphProblem& problem, const TrajectoryPair& iterate);

  /// Sets x, u, a, b (and what A(), B() return) at time t.
  void at(double t);
  Vector x, u, a, b;
  /// A = f_x, B = f_u at the current time, full (nx x nx, nx x nu): built on first use
  /// after at() (the Riccati right-hand sides only need the products below).
  const Matrix& A() const;
  const Matrix& B() const;

  /// Products with A and B at the current time (after at()), using their structure:
  /// q' = qdot and q_kin'' = u are fixed, only the dynamic acceleration rows are dense.
  void multiplyATranspose(const Eigen::Ref<const Matrix>& m, Matrix& out) const;  ///< A' m
  void multiplyBTranspose(const Eigen::Ref<const Matrix>& m, Matrix& out) const;  ///< B' m
  void multiplyA(const Vector& z, Vector& out) const;                             ///< A z
  void multiplyB(const Vector& v, Vector& out) const;                             ///< B v

  /// Prepares the table of the Newton terms sum_k q_k f^k_xx and sum_k q_k f^k_xu at
  /// grid times about `spacing` (s) apart (with a cost on the tensions, plus its
  /// gradient in them times their Hessians: the curvature the cost's own Gauss-Newton
  /// Hessian leaves out). Entries are computed when first needed, in
  /// chunks on `threads` threads, from T backward (the order the Riccati pass asks):
  /// a Newton attempt that fails near T has paid only for the terms it used.
  /// With `convexify`, each table time also gets the least addition D to the state
  /// curvature that makes the Newton model's pointwise Hessian positive semidefinite:
  /// with Qo = l_xx + hxx, So = l_xu + hxu, Ro = l_uu (the cost's full Hessians there),
  /// D lifts the negative eigenvalues of the Schur complement Qo - So Ro^-1 So' to zero
  /// (So and Ro are kept: where that complement is semidefinite, D = 0 and the model is
  /// Newton's own).
  void tabulateNewtonTerms(const DenseTrajectory& costate, double spacing, int threads, bool convexify = false);
  /// Newton terms at t (after tabulateNewtonTerms): exact at the table times, quintic
  /// Hermite in between (C2; derivatives from five-point differences: local). With
  /// useConvexifiedNewtonTerms(true), hess_xx includes the table's addition D.
  void newtonTerms(double t, Matrix& hess_xx, Matrix& hess_xu);
  void useConvexifiedNewtonTerms(bool on) { use_convexified_ = on; }
  /// The largest addition D (its largest eigenvalue) over the table times computed so far.
  double largestConvexification() const;
  /// Table times whose terms have been computed so far.
  int newtonTermsComputed() const;

  /// The running cost's gradient and Hessian of the given kind at the current time
  /// (after at()): computed on first use there. (A cost on the tensions: its Gauss-Newton
  /// Hessian; the tensions' curvature is in the Newton terms.)
  const CostDerivatives& costDerivatives(Hessian kind);
  /// With a cost on the tensions (Cost::dependsOnTensions): the tensions at the current
  /// time (N; exact at the iterate's state and input if a term needs them so,
  /// Cost::needsExactTensions, else interpolated from the linearization table) and
  /// their Jacobian (from the table).
  const Vector& tensions() const { return tensions_; }
  Eigen::Map<const Matrix> tensionJacobian() const;

  const MorphProblem& problem() const { return problem_; }
  Cost& cost() { return cost_; }
  /// The knot spacing (s) the linearization was asked for.
  double spacing() const { return spacing_; }

 private:
  const MorphProblem& problem_;
  const TrajectoryPair& iterate_;
  Cost cost_;
  double cached_time_;
  CostDerivatives cost_derivatives_[2];  // by Hessian kind
  double cost_derivatives_time_[2];
  double spacing_;
  CubicSpline linearization_table_;
  Vector buffer_;  // at cached_time_: A's and B's dynamic rows, transposed
  std::optional<ModelData> tension_data_;  // with exact tensions: the dynamics at cached_time_
  Vector tensions_;                        // with a cost on the tensions: at cached_time_
  void fillFullJacobians() const;
  mutable Matrix a_full_, b_full_;
  mutable bool full_current_ = false;  // a_full_, b_full_ are at cached_time_
  struct NewtonTable {
    std::vector<double> times;
    Matrix states, inputs, costates;  // along the iterate at the table times
    Matrix values;                    // one column per time; valid from column `first_computed` on
    int first_computed = 0;
    int threads = 1;
    int segment = 0;  // cache of the last segment
    bool convexify = false;  // values also hold D (nx x nx) after hxx and hxu
    Vector largest_addition;  // per table time: D's largest eigenvalue
    Vector buffer;
  } newton_;
  bool use_convexified_ = false;
  /// Computes the table's columns from `column` up to the first one computed.
  void computeNewtonColumnsFrom(int column);
};

/// A time-varying gain K(t) (nu x nx): a cubic spline through its values at the times the
/// Riccati pass kept (the regulator: its step ends and T).
class FeedbackGain {
 public:
  FeedbackGain() = default;
  FeedbackGain(int rows, int cols, CubicSpline packed) : rows_(rows), cols_(cols), packed_(std::move(packed)) {}
  void evaluate(double t, Matrix& k) const;
  void evaluate(double t, Matrix& k, Matrix& k_dot) const;  ///< also dK/dt

 private:
  int rows_ = 0, cols_ = 0;
  CubicSpline packed_;  // column-major entries of K
  mutable Vector buffer_, rate_buffer_;
};

/// Outcome of a backward or forward LQ solve.
struct LqOutcome {
  bool ok = false;
  bool cancelled = false;
  std::string message;
  long riccati_steps = 0;  ///< integrator steps of the (backward) Riccati pass
  double failed_at = 0.0;  ///< s: where a failed pass stopped (a Riccati's escape)
};

/// The Newton model's regularization over time, mu(t) >= 0 (solveDescent): one value
/// per equal segment of the horizon, taken at the segments' centres and linear in
/// between (constant before the first centre and after the last).
struct RegularizationProfile {
  RegularizationProfile() = default;
  RegularizationProfile(double start, double end, double segment);
  double start = 0.0, segment = 1.0;
  std::vector<double> values;
  double at(double t) const;
  double largest() const;
  /// The segment holding t (clamped).
  int segmentOf(double t) const;
};

/// Regulator Riccati -Pr' = A'Pr + Pr A - Pr B Rr^-1 B' Pr + Qr, Pr(T) = Pr1, with
/// Qr, Rr, Pr1 the problem's regulator weights scaled by the options; gain Kr = Rr^-1 B' Pr.
LqOutcome solveRegulator(LocalModel& local, const SolverOptions& options, CvodesIntegrator& integrator,
                         FeedbackGain& gain, const std::atomic<bool>* cancel);

/// Costate of the projected system: -q' = (A - B Kr)' q + a - Kr' b, q(T) = r1; with no
/// regulator, of the open-loop system: -q' = A' q + a.
LqOutcome solveCostate(LocalModel& local, const FeedbackGain* regulator, const SolverOptions& options,
                       CvodesIntegrator& integrator, DenseTrajectory& costate,
                       const std::atomic<bool>* cancel);

/// Descent direction of the LQ subproblem with model weights
///   Qo = l_xx (+ Newton term), So = l_xu (+ Newton term), Ro = l_uu, Po = m_xx
/// (steepest descent in the cost's own metric, the Gauss-Newton Hessians; or Newton,
/// with the cost's full Hessians and the dynamics' second derivatives, if local has
/// Newton terms). A constant diagonal cost Hessian (the tracking terms) is used as such.
struct DescentDirection {
  DenseTrajectory z, v;
  double descent = 0.0;  ///< Dh . zeta
};
/// `max_riccati_steps` > 0 caps the Riccati pass's steps (a Newton model that is not
/// positive definite shows as a Riccati that stiffens on its way to a conjugate point).
/// `gains`, if given, receives the LQ solution's gains (vec Ko, vo; nu (nx + 1) channels)
/// in time, as the forward pass used them: for a later simplified Newton direction.
/// `regularization` mu(t) (Newton only) blends the Newton model toward the Gauss-Newton
/// one at each time: its weights are the Gauss-Newton Hessians plus rho = 1 / (1 + mu)
/// times the rest (the cost's residual curvature, the dynamics' Newton terms), which is
/// mu times the Gauss-Newton Hessians added to Newton's, scaled by 1 / (1 + mu): between
/// Newton (mu = 0) and steepest descent in the cost's metric (mu large), convex for mu
/// large enough where the Gauss-Newton Hessians are positive definite, with the
/// direction's length kept. Regularized only where it is needed, the model stays
/// Newton's elsewhere:
/// where the Riccati escapes (in segment k of the profile), mu is raised tenfold (from
/// `first_regularization`) on segments k and k + 1, and the pass resumes from the
/// start of segment k + 1's end (its state there kept as it passed), up to `retries`
/// times. The profile keeps what was raised; `note` receives where.
LqOutcome solveDescent(LocalModel& local, bool newton, const SolverOptions& options,
                       CvodesIntegrator& integrator, DescentDirection& direction,
                       const std::atomic<bool>* cancel, long max_riccati_steps = 0, CubicSpline* gains = nullptr,
                       RegularizationProfile* regularization = nullptr, int retries = 0,
                       double first_regularization = 0.1, std::string* note = nullptr);

/// A descent direction with a kept feedback gain: the descent LQ solution with the gain
/// Ko of `gains` (solveDescent's, of an earlier direction about a nearby iterate: a
/// simplified Newton direction, or a steepest one) instead of a new Riccati pass; only the affine term -r' = (A - B Ko)' r + a - Ko' b, r(T) = r1, with
/// vo = Ro^-1 (B' r + b), is solved about `local`, then the forward pass. Its Dh . zeta
/// is exact for the direction it returns (which is not the exact Newton direction).
LqOutcome solveDescentWithGain(LocalModel& local, const CubicSpline& gains, const SolverOptions& options,
                               CvodesIntegrator& integrator, DescentDirection& direction,
                               const std::atomic<bool>* cancel);

/// Dh . zeta of any direction zeta = (z, v) about local's iterate:
/// int a'z + b'v dt + r1' z(T), by Simpson's rule on the problem grid's intervals.
double descentDerivative(LocalModel& local, const DenseTrajectory& z, const DenseTrajectory& v);

/// Packs the upper triangle of a symmetric matrix (column by column) and back.
void packSymmetric(const Matrix& p, Eigen::Ref<Vector> packed);
void unpackSymmetric(const Eigen::Ref<const Vector>& packed, Matrix& p);

}  // namespace marionette_morph
