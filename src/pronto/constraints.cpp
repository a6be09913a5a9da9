#include "marionette_morph/pronto/constraints.hpp"

#include <cmath>
#include <algorithm>
#include <cstdio>

namespace marionette_morph {

int ConstraintSet::count() const {
  int n = static_cast<int>(min_tension.size());
  for (const VariableBound& b : bounds) n += std::isfinite(b.lower) + std::isfinite(b.upper);
  return n;
}

void ConstraintSet::margins(const Vector& x, const Vector& tension, Vector& c) const {
  c.resize(count());
  const int ns = static_cast<int>(min_tension.size());
  for (int s = 0; s < ns; ++s) c[s] = (tension[s] - min_tension[s]) / tension_scale;
  int j = ns;
  for (const VariableBound& b : bounds) {
    const double range = std::isfinite(b.upper - b.lower) ? b.upper - b.lower : 1.0;
    if (std::isfinite(b.lower)) c[j++] = (x[b.variable] - b.lower) / range;
    if (std::isfinite(b.upper)) c[j++] = (b.upper - x[b.variable]) / range;
  }
}

double ConstraintSet::scale(int j) const {
  int k = static_cast<int>(min_tension.size());
  if (j < k) return tension_scale;
  for (const VariableBound& b : bounds) {
    const double range = std::isfinite(b.upper - b.lower) ? b.upper - b.lower : 1.0;
    k += std::isfinite(b.lower) + std::isfinite(b.upper);
    if (j < k) return range;
  }
  return 1.0;
}

std::string ConstraintSet::describe(const Model& model, int j) const {
  const int ns = static_cast<int>(min_tension.size());
  char text[200];
  if (j < ns) {
    std::snprintf(text, sizeof text, "tension of '%s' >= %g N", model.stringNames()[j].c_str(), min_tension[j]);
    return text;
  }
  int k = ns;
  for (const VariableBound& b : bounds) {
    const std::string& name = model.configurationNames()[b.variable];
    if (std::isfinite(b.lower) && k++ == j) {
      std::snprintf(text, sizeof text, "%s >= %g m", name.c_str(), b.lower);
      return text;
    }
    if (std::isfinite(b.upper) && k++ == j) {
      std::snprintf(text, sizeof text, "%s <= %g m", name.c_str(), b.upper);
      return text;
    }
  }
  return "constraint " + std::to_string(j);
}

ConstraintSet modelConstraints(const Model& model, bool taut) {
  ConstraintSet set;
  const ModelDescription& d = model.description();
  double weight = 0.0;
  for (const BodyDescription& b : d.bodies) weight += b.mass;
  weight *= d.gravity.norm();
  set.tension_scale = weight > 0 ? weight : 1.0;
  if (taut) {
    set.min_tension.resize(model.numStrings());
    for (int s = 0; s < model.numStrings(); ++s) set.min_tension[s] = d.strings[s].min_tension;
  }
  for (const RigLimit& limit : d.rig_limits) {
    VariableBound bound;
    bound.variable = model.configurationIndex(limit.variable);
    if (bound.variable < model.numDynamic())
      throw MorphError("model '" + model.name() + "': rig limit on '" + limit.variable + "': not a kinematic variable");
    bound.lower = limit.lower;
    bound.upper = limit.upper;
    set.bounds.push_back(bound);
  }
  return set;
}

double relaxedLogBarrier(double c, double delta, double* d1, double* d2) {
  if (c > delta) {
    if (d1) *d1 = -1.0 / c;
    if (d2) *d2 = 1.0 / (c * c);
    return -std::log(c);
  }
  const double r = (c - 2.0 * delta) / delta;
  if (d1) *d1 = r / delta;
  if (d2) *d2 = 1.0 / (delta * delta);
  return 0.5 * (r * r - 1.0) - std::log(delta);
}

namespace {
/// eps sum_j beta_delta(c_j) (makeConstraintBarrier). The tension margins' gradients are
/// the tension Jacobian's rows over the scale; the bounds' are unit vectors. Stateless:
/// one term serves every thread.
class ConstraintBarrier : public CostTerm {
 public:
  ConstraintBarrier(const Model& model, std::shared_ptr<const ConstraintSet> set, double eps, double delta,
                    std::shared_ptr<const ConstraintShift> shift)
      : CostTerm("constraints", eps, 0.0), set_(std::move(set)), delta_(delta), shift_(std::move(shift)), nx_(model.numState()),
        nu_(model.numInput()), strings_(static_cast<int>(set_->min_tension.size())) {}

  double value(CostData& data) const override {
    double sum = 0.0;
    for (int s = 0; s < strings_; ++s) sum += relaxedLogBarrier(tensionMargin(data, s), delta_);
    forEachBound(data, [&](int, double c, double) { sum += relaxedLogBarrier(c, delta_); });
    return sum;
  }

  void addDerivatives(CostData& data, double scale, const Hessian* hessian, CostDerivatives& out) const override {
    if (strings_ > 0) {
      const Matrix& jacobian = data.tensionJacobian();
      const double inverse = 1.0 / set_->tension_scale;
      for (int s = 0; s < strings_; ++s) {
        double d1 = 0.0, d2 = 0.0;
        relaxedLogBarrier(tensionMargin(data, s), delta_, &d1, &d2);
        const auto cx = jacobian.row(s).head(nx_), cu = jacobian.row(s).tail(nu_);
        const double g = scale * d1 * inverse, h = scale * d2 * inverse * inverse;
        out.lx.noalias() += g * cx.transpose();
        out.lu.noalias() += g * cu.transpose();
        if (!hessian) continue;
        out.lxx.noalias() += h * cx.transpose() * cx;
        out.lxu.noalias() += h * cx.transpose() * cu;
        out.luu.noalias() += h * cu.transpose() * cu;
      }
    }
    forEachBound(data, [&](int variable, double c, double gradient) {
      double d1 = 0.0, d2 = 0.0;
      relaxedLogBarrier(c, delta_, &d1, &d2);
      out.lx[variable] += scale * d1 * gradient;
      if (hessian) out.lxx(variable, variable) += scale * d2 * gradient * gradient;
    });
  }

  void addTensionGradient(CostData& data, double scale, Vector& c) const override {
    for (int s = 0; s < strings_; ++s) {
      double d1 = 0.0;
      relaxedLogBarrier(tensionMargin(data, s), delta_, &d1);
      c[s] += scale * d1 / set_->tension_scale;
    }
  }
  bool dependsOnInput() const override { return strings_ > 0; }
  bool dependsOnTensions() const override { return strings_ > 0; }
  bool needsExactTensions() const override { return strings_ > 0; }
  bool isConstraint() const override { return true; }

 private:
  double tensionMargin(CostData& data, int s) const {
    return (data.tension()[s] - set_->min_tension[s]) / set_->tension_scale - shift(s, data.t());
  }
  /// f(variable, margin, d margin / d variable) for every finite bound.
  template <class F>
  void forEachBound(CostData& data, F&& f) const {
    const Vector& x = data.x();
    int j = strings_;
    for (const VariableBound& b : set_->bounds) {
      const double range = std::isfinite(b.upper - b.lower) ? b.upper - b.lower : 1.0;
      if (std::isfinite(b.lower)) {
        f(b.variable, (x[b.variable] - b.lower) / range - shift(j, data.t()), 1.0 / range);
        ++j;
      }
      if (std::isfinite(b.upper)) {
        f(b.variable, (b.upper - x[b.variable]) / range - shift(j, data.t()), -1.0 / range);
        ++j;
      }
    }
  }
  double shift(int j, double t) const { return shift_ ? shift_->at(j, t) : 0.0; }
  std::shared_ptr<const ConstraintSet> set_;
  double delta_;
  std::shared_ptr<const ConstraintShift> shift_;
  int nx_, nu_, strings_;
};
}  // namespace

std::shared_ptr<const CostTerm> makeConstraintBarrier(const Model& model, std::shared_ptr<const ConstraintSet> set,
                                                      double eps, double delta,
                                                      std::shared_ptr<const ConstraintShift> shift) {
  if (!set) throw MorphError("constraint barrier: no constraints");
  if (set->min_tension.size() != 0 && set->min_tension.size() != model.numStrings())
    throw MorphError("constraint barrier: min_tension has " + std::to_string(set->min_tension.size()) +
                     " entries, the model " + std::to_string(model.numStrings()) + " strings");
  if (!(delta > 0) || !std::isfinite(delta) || !(eps >= 0) || !std::isfinite(eps))
    throw MorphError("constraint barrier: needs eps >= 0 and delta > 0");
  if (shift && shift->values.rows() != set->count())
    throw MorphError("constraint barrier: the shift has " + std::to_string(shift->values.rows()) + " rows, not one per constraint");
  return std::make_shared<ConstraintBarrier>(model, std::move(set), eps, delta, shift);
}

namespace {
/// f(t, x, tension, c) at the evaluation times of a trajectory: the union of both
/// trajectories' knots and `subdivisions` - 1 points inside each interval between them.
template <class F>
void forEachEvaluation(const Model& model, const ConstraintSet& set, const DenseTrajectory& x,
                       const DenseTrajectory& u, int subdivisions, F&& f) {
  if (x.empty()) return;
  ModelData data(model);
  Vector xt(model.numState()), ut(model.numInput()), c;
  std::vector<double> knots = x.times();
  knots.insert(knots.end(), u.times().begin(), u.times().end());
  std::sort(knots.begin(), knots.end());
  knots.erase(std::unique(knots.begin(), knots.end()), knots.end());
  const int parts = std::max(subdivisions, 1);
  for (size_t k = 0; k < knots.size(); ++k) {
    const int points = k + 1 < knots.size() ? parts : 1;
    for (int p = 0; p < points; ++p) {
      const double t = k + 1 < knots.size() ? knots[k] + (knots[k + 1] - knots[k]) * p / parts : knots[k];
      x.evaluate(t, xt);
      u.evaluate(t, ut);
      if (model.numStrings() > 0) computeDynamics(model, data, xt, ut);
      set.margins(xt, data.tension, c);
      f(t, xt, data.tension, c);
    }
  }
}
}  // namespace

double ConstraintShift::at(int j, double t) const {
  if (times.empty()) return 0.0;
  if (t <= times.front()) return values(j, 0);
  if (t >= times.back()) return values(j, values.cols() - 1);
  const int k = static_cast<int>(std::upper_bound(times.begin(), times.end(), t) - times.begin()) - 1;
  const double s = (t - times[k]) / (times[k + 1] - times[k]);
  return (1.0 - s) * values(j, k) + s * values(j, k + 1);
}

bool updateShift(const Model& model, const ConstraintSet& set, const DenseTrajectory& x, const DenseTrajectory& u,
                 double floor, ConstraintShift& shift) {
  const int n = static_cast<int>(shift.times.size());
  if (shift.values.rows() != set.count() || shift.values.cols() != n)
    throw MorphError("updateShift: the shift table does not match the constraints and its times");
  // Per table time, each constraint's least margin over the times around it.
  Matrix least = Matrix::Constant(set.count(), n, std::numeric_limits<double>::infinity());
  forEachEvaluation(model, set, x, u, 4, [&](double t, const Vector&, const Vector&, const Vector& c) {
    const int right = static_cast<int>(std::lower_bound(shift.times.begin(), shift.times.end(), t) - shift.times.begin());
    for (const int k : {right - 1, right})
      if (k >= 0 && k < n) least.col(k) = least.col(k).cwiseMin(c);
  });
  bool violated = false;
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < set.count(); ++j) {
      const double c = least(j, k);
      if (!std::isfinite(c)) continue;
      if (c < 0.0) {
        shift.values(j, k) += 1.5 * -c;
        violated = true;
      } else {
        shift.values(j, k) = std::max(floor, shift.values(j, k) - 0.5 * c);
      }
    }
  return violated;
}

ConstraintReport checkConstraints(const Model& model, const ConstraintSet& set, const DenseTrajectory& x,
                                  const DenseTrajectory& u, int subdivisions) {
  ConstraintReport report;
  const int ns = model.numStrings();
  const bool taut = set.min_tension.size() > 0;
  report.least_tension.setConstant(ns, std::numeric_limits<double>::infinity());
  report.least_tension_time.setZero(ns);
  report.below_min_tension.resize(ns);
  report.bound_margin.setConstant(static_cast<int>(set.bounds.size()), std::numeric_limits<double>::infinity());
  std::vector<bool> below(ns, false);
  forEachEvaluation(model, set, x, u, subdivisions, [&](double t, const Vector& xt, const Vector& tension, const Vector& c) {
    for (int s = 0; s < ns; ++s) {
      if (tension[s] < report.least_tension[s]) {
        report.least_tension[s] = tension[s];
        report.least_tension_time[s] = t;
      }
      const bool is_below = tension[s] < (taut ? set.min_tension[s] : 0.0);
      auto& intervals = report.below_min_tension[s];
      if (is_below && !below[s]) intervals.push_back({t, t});
      if (is_below) intervals.back().second = t;
      below[s] = is_below;
    }
    for (int j = 0; j < c.size(); ++j)
      if (c[j] < report.least_margin) {
        report.least_margin = c[j];
        report.least_constraint = j;
        report.least_time = t;
      }
    for (size_t b = 0; b < set.bounds.size(); ++b) {
      const double value = xt[set.bounds[b].variable];
      const double inside = std::min(value - set.bounds[b].lower, set.bounds[b].upper - value);
      report.bound_margin[static_cast<int>(b)] = std::min(report.bound_margin[static_cast<int>(b)], inside);
    }
  });
  return report;
}

}  // namespace marionette_morph
