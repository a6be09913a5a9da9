// The morph's running and terminal cost as a sum of named terms (after Crocoddyl's
// cost sum of residuals and activations):
//
//   l(t, x, u) = sum_k w_k  r_k(t, x, u)' W_k r_k(t, x, u)
//   m(x)       = sum_k w_k^T r_k(T, x, 0)' W_k r_k(T, x, 0)
//
// Each term compares one thing with its reference along the desired trajectory (a
// residual r_k, with per-component weights W_k: a weighted quadratic activation) and
// has a running weight w_k and a terminal weight w_k^T. The optimizer only sees the
// sum: its value, gradient (l_x, l_u) and Hessian, either the Gauss-Newton part
// 2 r_x' W r_x (positive semidefinite: the steepest-descent metric) or the full one
// with the residual's own curvature (the Newton model). Nothing in the LQ solvers
// knows which terms exist. ROS-free.
//
// The terms:
//   - state tracking: x - x_d(t), weights per state (the joint-angle cost of the
//     paper; the arm's whole cost);
//   - input tracking: u - u_d(t), weights per input;
//   - body orientation: R_b(q) - R_b(q_d(t)) per body (its nine entries: the chordal
//     distance |R - R_d|_F^2 = 4 (1 - cos theta) = 2 theta^2 (1 - theta^2 / 12 + ...),
//     smooth for every rotation error theta, the half-turn included, where the rotation
//     vector log(R_d' R) is not);
//   - body position: p(q) - p(q_d(t)) for points fixed on bodies (m).
// The body terms compare the marionette with itself at the desired configuration:
// what a limb's joint angles say (which spin where an Euler chain is singular) does
// not enter, only where the limb is and which way it points.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "marionette_morph/core/kinematics.hpp"
#include "marionette_morph/core/model.hpp"
#include "marionette_morph/mapping/desired_trajectory.hpp"

namespace marionette_morph {

/// Which Hessian a term adds: the Gauss-Newton part 2 r_x' W r_x, or that plus the
/// residual curvature 2 sum_i (W r)_i d2 r_i.
enum class Hessian { kGaussNewton, kFull };

/// Gradient and Hessian of a cost at one (t, x, u), summed over terms.
struct CostDerivatives {
  Vector lx, lu;
  Matrix lxx, lxu, luu;
  /// Sizes for the model and zeroes everything.
  void reset(int nx, int nu);
};

/// One evaluation's shared workspace (not thread-safe: one per thread): the point
/// (t, x, u), and what several terms read there, computed once: the desired state and
/// input, the body frames at q and at the desired configuration.
class CostData {
 public:
  CostData(const Model& model, const DesiredTrajectory& desired);
  /// Moves to (t, x, u); what is computed there is recomputed on first use.
  void at(double t, const Vector& x, const Vector& u);
  double t() const { return t_; }
  const Vector& x() const { return *x_; }
  const Vector& u() const { return *u_; }
  const Vector& desiredState();
  const Vector& desiredInput();
  const BodyFrames& frames();
  const BodyFrames& desiredFrames();
  /// The strings' tensions at (x, u) (N) and their Jacobian d tension / d(x, u)
  /// (strings x (nx + nu)): computed on first use, unless provideTensions gave them.
  const Vector& tension();
  const Matrix& tensionJacobian();
  /// Tensions and their Jacobian at this point from the caller (a linearization that
  /// has them tabulated); valid until the next at().
  void provideTensions(const Eigen::Ref<const Vector>& tension, const Eigen::Ref<const Matrix>& jacobian);
  /// Tensions alone (a dynamics solve the caller made at this point); their Jacobian is
  /// still computed on first use.
  void provideTensions(const Eigen::Ref<const Vector>& tension);
  const Model& model() const { return model_; }

 private:
  const Model& model_;
  const DesiredTrajectory& desired_;
  double t_ = 0.0;
  const Vector* x_ = nullptr;
  const Vector* u_ = nullptr;
  bool have_desired_ = false, have_frames_ = false, have_desired_frames_ = false;
  int have_tensions_ = 0;  // 1: tensions, 2: with their Jacobian
  ModelData dynamics_;
  Vector tension_;
  Matrix tension_jacobian_;
  double desired_time_ = 0.0;  // of xd_, ud_ and desired_frames_
  Vector xd_, ud_;
  BodyFrames frames_, desired_frames_;
};

class CostTerm {
 public:
  CostTerm(std::string name, double weight, double terminal_weight)
      : name_(std::move(name)), weight_(weight), terminal_weight_(terminal_weight) {}
  virtual ~CostTerm() = default;
  const std::string& name() const { return name_; }
  double weight() const { return weight_; }
  double terminalWeight() const { return terminal_weight_; }

  /// r' W r at data's point (without the term's weight).
  virtual double value(CostData& data) const = 0;
  /// Adds scale times its gradient to (lx, lu) and, if `hessian` is given, scale times
  /// its Hessian of that kind to (lxx, lxu, luu).
  virtual void addDerivatives(CostData& data, double scale, const Hessian* hessian, CostDerivatives& out) const = 0;
  /// If the term's Hessian (both kinds) is the same everywhere and diagonal: adds it,
  /// without the term's weight, to the state and input diagonals and returns true.
  virtual bool addConstantDiagonalHessian(Vector& state, Vector& input) const {
    (void)state;
    (void)input;
    return false;
  }
  /// Whether it depends on the input (a terminal cost must not).
  virtual bool dependsOnInput() const { return false; }
  /// Whether it reads the strings' tensions. Such a term gives its Gauss-Newton
  /// Hessian through addDerivatives (both kinds) and its gradient in the tensions
  /// through addTensionGradient: the tensions' own curvature, weighted by it, is the
  /// dynamics' (the Newton table's: computeDynamicsSecondDerivatives).
  virtual bool dependsOnTensions() const { return false; }
  /// Whether it needs the tensions exactly at every evaluation (a barrier: it turns
  /// sharply near its limit, and an interpolated tension moves the turn). A smooth term
  /// takes them interpolated from the linearization table, as A and B are.
  virtual bool needsExactTensions() const { return false; }
  /// Whether it is a constraint's barrier (constraints.hpp), not a tracking term: the
  /// reports keep its part apart from the tracking cost.
  virtual bool isConstraint() const { return false; }
  /// Adds scale times d(its value)/d tension to c (one entry per string).
  virtual void addTensionGradient(CostData& data, double scale, Vector& c) const {
    (void)data;
    (void)scale;
    (void)c;
  }

 private:
  std::string name_;
  double weight_, terminal_weight_;
};

/// The terms of a morph's cost (immutable once built; shared by every thread).
struct CostModel {
  std::vector<std::shared_ptr<const CostTerm>> terms;
  /// Throws MorphError for a repeated or empty name, a negative or non-finite weight,
  /// or a terminal weight on a term that depends on the input.
  void validate() const;
};

/// (x - x_d(t))' diag(weights) (x - x_d(t)) (the joint-angle and rate tracking).
std::shared_ptr<const CostTerm> makeStateTracking(std::string name, Vector weights, double weight = 1.0,
                                                  double terminal_weight = 1.0);
/// (u - u_d(t))' diag(weights) (u - u_d(t)).
std::shared_ptr<const CostTerm> makeInputTracking(std::string name, Vector weights, double weight = 1.0);

/// A body whose world orientation is tracked, with its weight (chordal: weight *
/// |R - R_d|_F^2 ~ 2 weight theta^2 for small errors; geodesic: weight * theta^2).
struct TrackedBody {
  std::string body;
  double weight = 1.0;
};
/// How an orientation error is measured: kChordal, |R - R_d|_F^2 = 4 (1 - cos theta)
/// (about 2 theta^2 for small errors; flat and concave near a half turn), or
/// kGeodesic, theta^2 = |log(R R_d')|^2 (rad^2; convex in theta up to a half turn).
enum class OrientationMetric { kChordal, kGeodesic };
/// sum_b weight_b |R_b(q) - R_b(q_d(t))|_F^2 (chordal), or sum_b weight_b theta_b^2
/// (geodesic: theta_b the angle of R_b(q) R_b(q_d(t))').
std::shared_ptr<const CostTerm> makeBodyOrientation(const Model& model, std::string name,
                                                    std::vector<TrackedBody> bodies, double weight = 1.0,
                                                    double terminal_weight = 1.0,
                                                    OrientationMetric metric = OrientationMetric::kChordal);

/// A point fixed on a body (offset in the body's frame, m), with its weight (1 / m^2).
struct TrackedPoint {
  std::string name;
  std::string body;
  Vector3 offset = Vector3::Zero();
  double weight = 1.0;
};
/// sum_p weight_p |p(q) - p(q_d(t))|^2.
std::shared_ptr<const CostTerm> makeBodyPosition(const Model& model, std::string name,
                                                 std::vector<TrackedPoint> points, double weight = 1.0,
                                                 double terminal_weight = 1.0);

/// Keeps the middle joints of z-y-x chains (a shoulder's, a hip's) away from their
/// singular set b = +-pi/2, where the chain's outer hinges turn about one axis with no
/// inertia between them and its dynamics are singular (stiff without bound near it):
///   sum_j weight ((c0 - cos^2 b_j) / c0)^3  where cos^2 b_j < c0 = sin^2(margin),
/// zero elsewhere (twice continuously differentiable; the optimum away from the set is
/// untouched). A residual r = cos^2 b with a one-sided cubic activation.
std::shared_ptr<const CostTerm> makeSingularityGuard(const Model& model, std::string name,
                                                     std::vector<std::string> middle_joints, double margin_rad,
                                                     double weight = 1.0);

/// sum_s weight (tension_s(x, u) / scale)^2 (N): the strings' effort.
std::shared_ptr<const CostTerm> makeTensionEffort(const Model& model, std::string name, double scale,
                                                  double weight = 1.0);

/// What the body terms report: the tracked bodies and points of a cost model (every
/// orientation and position term's), for per-body and per-point errors.
std::vector<TrackedBody> trackedBodies(const CostModel& cost);
std::vector<TrackedPoint> trackedPoints(const CostModel& cost);

/// Evaluates a cost model along a problem's desired trajectory: the sum and its
/// derivatives. One per thread (its data is a workspace).
class Cost {
 public:
  Cost(const Model& model, std::shared_ptr<const CostModel> cost, const DesiredTrajectory& desired, double end_time);

  double running(double t, const Vector& x, const Vector& u);
  /// The same, and the constraint terms' part of it (CostTerm::isConstraint).
  double running(double t, const Vector& x, const Vector& u, double& constraint_part);
  /// The same with the tensions at (x, u) given (CostData::provideTensions): no dynamics
  /// solve of its own.
  double running(double t, const Vector& x, const Vector& u, const Eigen::Ref<const Vector>& tension,
                 double* constraint_part);
  /// Whether some term is a constraint's barrier.
  bool hasConstraintTerms() const { return constraint_terms_; }
  /// a = l_x, b = l_u.
  void runningGradient(double t, const Vector& x, const Vector& u, Vector& a, Vector& b);
  /// Gradient and Hessian of the given kind (out.lxx, lxu, luu).
  void runningDerivatives(double t, const Vector& x, const Vector& u, Hessian hessian, CostDerivatives& out);
  double terminal(const Vector& x_end);
  Vector terminalGradient(const Vector& x_end);
  /// m_xx of the given kind.
  Matrix terminalHessian(const Vector& x_end, Hessian hessian);
  /// Whether some term reads the tensions (CostTerm::dependsOnTensions).
  bool dependsOnTensions() const { return tensions_; }
  /// Whether some term needs them exactly (CostTerm::needsExactTensions).
  bool needsExactTensions() const { return exact_tensions_; }
  /// c = d l / d tension at (t, x, u), summed over the terms that read the tensions.
  void tensionGradient(double t, const Vector& x, const Vector& u, Vector& c);
  /// The running gradient and Hessians with the tensions and their Jacobian given.
  void runningGradient(double t, const Vector& x, const Vector& u, const Eigen::Ref<const Vector>& tension,
                       const Eigen::Ref<const Matrix>& tension_jacobian, Vector& a, Vector& b);
  void runningDerivatives(double t, const Vector& x, const Vector& u, const Eigen::Ref<const Vector>& tension,
                          const Eigen::Ref<const Matrix>& tension_jacobian, Hessian hessian, CostDerivatives& out);
  /// Each term's weighted running value at (t, x, u), in the model's order.
  void runningTerms(double t, const Vector& x, const Vector& u, Eigen::Ref<Vector> values);
  /// Each term's weighted terminal value.
  void terminalTerms(const Vector& x_end, Eigen::Ref<Vector> values);

  /// True if every term's Hessian is constant and diagonal (the tracking terms only):
  /// the LQ solvers then use these diagonals and skip the per-time Hessians.
  bool constantHessian() const { return constant_; }
  const Vector& stateHessianDiagonal() const { return state_diagonal_; }      ///< l_xx (nx)
  const Vector& inputHessianDiagonal() const { return input_diagonal_; }      ///< l_uu (nu)
  const Vector& terminalHessianDiagonal() const { return terminal_diagonal_; } ///< m_xx (nx)

  const CostModel& model() const { return *cost_; }
  int numTerms() const { return static_cast<int>(cost_->terms.size()); }

 private:
  /// The running sum at data_'s point (and the constraint terms' part, if asked).
  double sumHere(double t, double* constraint_part);
  const Model& model_;
  std::shared_ptr<const CostModel> cost_;
  double end_time_;
  CostData data_;
  Vector zero_input_;
  /// The term's running weight.
  static double runningWeight(const CostTerm& term, double) { return term.weight(); }
  /// The gradient, and the derivatives, at data_'s point.
  void gradientHere(double t, Vector& a, Vector& b);
  void derivativesHere(double t, Hessian hessian, CostDerivatives& out);
  CostDerivatives scratch_;
  bool constant_ = false;
  bool tensions_ = false;
  bool exact_tensions_ = false;
  bool constraint_terms_ = false;
  Vector state_diagonal_, input_diagonal_, terminal_diagonal_;
};

}  // namespace marionette_morph
