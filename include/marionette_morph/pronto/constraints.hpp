// Inequality constraints of a morph and their relaxed log barrier (Hauser and Saccon,
// "A barrier function method for the optimization of trajectory functionals with
// constraints", IEEE CDC 2006):
//
//   taut strings:  tension_s(x, u) >= min_tension_s          (N; every string)
//   rig limits:    lower_i <= q_i <= upper_i                  (m; kinematic variables)
//
// Each constraint is written as a margin c_j(x, u) >= 0 in its own scale (tensions
// divided by the marionette's weight, positions by their range), and the optimizer
// minimizes h(xi) + eps int sum_j beta_delta(c_j) dt, where
//
//   beta_delta(c) = -ln c                                   for c >  delta
//   beta_delta(c) = ((c - 2 delta) / delta)^2 / 2 - 1/2 - ln delta   for c <= delta
//
// is finite and twice continuously differentiable for every c: an infeasible curve
// (strings that push) is a valid iterate. ProntoSolver lowers eps and delta in phases
// (SolverOptions::barrier_*), and at the final weight shifts the margins where the
// iterate still violates them (ConstraintShift), until every margin is positive.
// ROS-free.
#pragma once

#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "marionette_morph/core/model.hpp"
#include "marionette_morph/integration/dense_trajectory.hpp"
#include "marionette_morph/pronto/cost.hpp"

namespace marionette_morph {

/// Bounds on one configuration variable (a string's control-point coordinate or its
/// length, m); an infinite bound is none.
struct VariableBound {
  int variable = -1;  ///< configuration index
  double lower = -std::numeric_limits<double>::infinity();
  double upper = std::numeric_limits<double>::infinity();
};

/// What a morph's trajectory must satisfy besides its dynamics.
struct ConstraintSet {
  /// Per string, the least tension it may carry (N). Empty: bilateral strings (they may
  /// push: the paper's problem).
  Vector min_tension;
  std::vector<VariableBound> bounds;
  /// N: the tension margins' scale (the marionette's weight, sum m |g|).
  double tension_scale = 1.0;

  bool empty() const { return min_tension.size() == 0 && bounds.empty(); }
  /// The number of scalar constraints (each string's, each finite bound).
  int count() const;
  /// The scaled margins c_j at (x, u) given the strings' tensions there (any size if
  /// there is no string constraint), in order: strings, then each bound's lower, upper.
  void margins(const Vector& x, const Vector& tension, Vector& c) const;
  /// A name for constraint j ("tension of 'arm_l' >= 0.1 N", "string_x >= -0.5 m").
  std::string describe(const Model& model, int j) const;
  /// The scale of constraint j's margin: N for a tension, m for a limit (its margin in
  /// those units is c_j times this).
  double scale(int j) const;
};

/// The constraints of a model: every string's min_tension (taut = true) and the
/// model's rig limits. Validates them against the model.
ConstraintSet modelConstraints(const Model& model, bool taut);

/// beta_delta(c) and its first and second derivatives (d1, d2 may be null). delta > 0.
double relaxedLogBarrier(double c, double delta, double* d1 = nullptr, double* d2 = nullptr);

/// A margin asked for beyond each constraint, per constraint and time (linear between
/// `times`; values: constraints x times). While the iterate is infeasible the relaxed
/// barrier's quadratic part is a penalty that yields where a constraint is pressed, by
/// about its multiplier times delta^2 / eps; asking for that yield back where it was
/// seen reaches c >= 0 without stiffening the penalty (the multiplier update of an
/// augmented Lagrangian).
struct ConstraintShift {
  std::vector<double> times;
  Matrix values;
  double at(int j, double t) const;
};
/// The multiplier update: at each table time, each constraint's shift rises by 1.5 times
/// its violation around that time, or falls by half its margin there (not below
/// `floor`). Returns whether some constraint is violated.
bool updateShift(const Model& model, const ConstraintSet& set, const DenseTrajectory& x, const DenseTrajectory& u,
                 double floor, ConstraintShift& shift);

/// The barrier term eps sum_j beta_delta(c_j(x, u) - shift_j(t)) (its weight is eps):
/// named "constraints", running only. Its Gauss-Newton Hessian beta'' c_x c_x' is
/// positive semidefinite; the tensions' curvature enters the Newton model through
/// addTensionGradient.
std::shared_ptr<const CostTerm> makeConstraintBarrier(const Model& model, std::shared_ptr<const ConstraintSet> set,
                                                      double eps, double delta,
                                                      std::shared_ptr<const ConstraintShift> shift = nullptr);

/// How a trajectory meets its constraints, evaluated at the trajectory's knots and
/// between them (`subdivisions` points per knot interval).
struct ConstraintReport {
  double least_margin = std::numeric_limits<double>::infinity();  ///< min_j,t c_j (scaled)
  int least_constraint = -1;
  double least_time = 0.0;
  /// Per string: least tension (N) and when (s).
  Vector least_tension, least_tension_time;
  /// Per string, the intervals [first, last] (s) of evaluation times where the tension is
  /// below its min_tension (none for a performable result; bilateral strings: below 0).
  std::vector<std::vector<std::pair<double, double>>> below_min_tension;
  /// Per bound (ConstraintSet::bounds order): least distance inside it (m; negative: outside).
  Vector bound_margin;
  bool feasible() const { return least_margin >= 0.0; }
};
ConstraintReport checkConstraints(const Model& model, const ConstraintSet& set, const DenseTrajectory& x,
                                  const DenseTrajectory& u, int subdivisions = 4);

}  // namespace marionette_morph
