#include "marionette_morph/pronto/cost.hpp"

#include <cmath>
#include <set>

namespace marionette_morph {

void CostDerivatives::reset(int nx, int nu) {
  lx.setZero(nx);
  lu.setZero(nu);
  lxx.setZero(nx, nx);
  lxu.setZero(nx, nu);
  luu.setZero(nu, nu);
}

// ---------------------------------------------------------------------------
CostData::CostData(const Model& model, const DesiredTrajectory& desired)
    : model_(model), desired_(desired), dynamics_(model), xd_(model.numState()), ud_(model.numInput()) {}

void CostData::at(double t, const Vector& x, const Vector& u) {
  t_ = t;
  x_ = &x;
  u_ = &u;
  have_frames_ = false;
  have_tensions_ = 0;
  if (have_desired_ && desired_time_ != t) have_desired_ = have_desired_frames_ = false;
}

const Vector& CostData::desiredState() {
  if (!have_desired_) {
    desired_.evaluate(t_, xd_, ud_);
    desired_time_ = t_;
    have_desired_ = true;
  }
  return xd_;
}

const Vector& CostData::desiredInput() {
  desiredState();
  return ud_;
}

const BodyFrames& CostData::frames() {
  if (!have_frames_) {
    computeBodyFrames(model_, x_->head(model_.numConfiguration()), frames_);
    have_frames_ = true;
  }
  return frames_;
}

const Vector& CostData::tension() {
  if (have_tensions_ < 1) {
    computeDynamics(model_, dynamics_, *x_, *u_);
    tension_ = dynamics_.tension;
    have_tensions_ = 1;
  }
  return tension_;
}

const Matrix& CostData::tensionJacobian() {
  if (have_tensions_ < 2) {
    computeDynamicsDerivatives(model_, dynamics_, *x_, *u_);
    tension_ = dynamics_.tension;
    tension_jacobian_ = dynamics_.tension_jacobian;
    have_tensions_ = 2;
  }
  return tension_jacobian_;
}

void CostData::provideTensions(const Eigen::Ref<const Vector>& tension, const Eigen::Ref<const Matrix>& jacobian) {
  tension_ = tension;
  tension_jacobian_ = jacobian;
  have_tensions_ = 2;
}

void CostData::provideTensions(const Eigen::Ref<const Vector>& tension) {
  tension_ = tension;
  have_tensions_ = 1;
}

const BodyFrames& CostData::desiredFrames() {
  if (!have_desired_frames_ || !have_desired_) {
    computeBodyFrames(model_, desiredState().head(model_.numConfiguration()), desired_frames_);
    have_desired_frames_ = true;
  }
  return desired_frames_;
}

// ---------------------------------------------------------------------------
void CostModel::validate() const {
  std::set<std::string> names;
  for (const auto& term : terms) {
    if (!term) throw MorphError("cost: an empty term");
    if (term->name().empty()) throw MorphError("cost: a term without a name");
    if (!names.insert(term->name()).second) throw MorphError("cost: the term name '" + term->name() + "' is used twice");
    if (!std::isfinite(term->weight()) || term->weight() < 0 || !std::isfinite(term->terminalWeight()) ||
        term->terminalWeight() < 0)
      throw MorphError("cost: term '" + term->name() + "': weights must be finite and >= 0");
    if (term->dependsOnInput() && term->terminalWeight() != 0.0)
      throw MorphError("cost: term '" + term->name() + "' depends on the input: it cannot have a terminal weight");
  }
}

// ---------------------------------------------------------------------------
Cost::Cost(const Model& model, std::shared_ptr<const CostModel> cost, const DesiredTrajectory& desired, double end_time)
    : model_(model), cost_(std::move(cost)), end_time_(end_time), data_(model, desired),
      zero_input_(Vector::Zero(model.numInput())) {
  const int nx = model.numState(), nu = model.numInput();
  state_diagonal_.setZero(nx);
  input_diagonal_.setZero(nu);
  terminal_diagonal_.setZero(nx);
  for (const auto& term : cost_->terms) {
    tensions_ |= term->dependsOnTensions();
    exact_tensions_ |= term->dependsOnTensions() && term->needsExactTensions();
    constraint_terms_ |= term->isConstraint();
  }
  constant_ = true;
  for (const auto& term : cost_->terms) {
    Vector s = Vector::Zero(nx), i = Vector::Zero(nu);
    if (!term->addConstantDiagonalHessian(s, i)) {
      constant_ = false;
      break;
    }
    state_diagonal_ += term->weight() * s;
    input_diagonal_ += term->weight() * i;
    terminal_diagonal_ += term->terminalWeight() * s;
  }
}

double Cost::running(double t, const Vector& x, const Vector& u) {
  data_.at(t, x, u);
  return sumHere(t, nullptr);
}

double Cost::running(double t, const Vector& x, const Vector& u, const Eigen::Ref<const Vector>& tension,
                     double* constraint_part) {
  data_.at(t, x, u);
  data_.provideTensions(tension);
  return sumHere(t, constraint_part);
}

double Cost::running(double t, const Vector& x, const Vector& u, double& constraint_part) {
  data_.at(t, x, u);
  return sumHere(t, &constraint_part);
}

double Cost::sumHere(double t, double* constraint_part) {
  double sum = 0.0;
  if (constraint_part) *constraint_part = 0.0;
  for (const auto& term : cost_->terms)
    if (const double w = runningWeight(*term, t); w != 0.0) {
      const double value = w * term->value(data_);
      sum += value;
      if (constraint_part && term->isConstraint()) *constraint_part += value;
    }
  return sum;
}

void Cost::runningGradient(double t, const Vector& x, const Vector& u, Vector& a, Vector& b) {
  data_.at(t, x, u);
  gradientHere(t, a, b);
}

void Cost::tensionGradient(double t, const Vector& x, const Vector& u, Vector& c) {
  data_.at(t, x, u);
  c.setZero(model_.numStrings());
  for (const auto& term : cost_->terms)
    if (term->dependsOnTensions() && term->weight() != 0.0) term->addTensionGradient(data_, runningWeight(*term, t), c);
}

void Cost::runningGradient(double t, const Vector& x, const Vector& u, const Eigen::Ref<const Vector>& tension,
                           const Eigen::Ref<const Matrix>& tension_jacobian, Vector& a, Vector& b) {
  data_.at(t, x, u);
  data_.provideTensions(tension, tension_jacobian);
  gradientHere(t, a, b);
}

void Cost::runningDerivatives(double t, const Vector& x, const Vector& u, const Eigen::Ref<const Vector>& tension,
                              const Eigen::Ref<const Matrix>& tension_jacobian, Hessian hessian, CostDerivatives& out) {
  data_.at(t, x, u);
  data_.provideTensions(tension, tension_jacobian);
  derivativesHere(t, hessian, out);
}

void Cost::runningDerivatives(double t, const Vector& x, const Vector& u, Hessian hessian, CostDerivatives& out) {
  data_.at(t, x, u);
  derivativesHere(t, hessian, out);
}

void Cost::gradientHere(double t, Vector& a, Vector& b) {
  scratch_.lx.setZero(model_.numState());
  scratch_.lu.setZero(model_.numInput());
  for (const auto& term : cost_->terms)
    if (const double w = runningWeight(*term, t); w != 0.0) term->addDerivatives(data_, w, nullptr, scratch_);
  a = scratch_.lx;
  b = scratch_.lu;
}

void Cost::derivativesHere(double t, Hessian hessian, CostDerivatives& out) {
  out.reset(model_.numState(), model_.numInput());
  for (const auto& term : cost_->terms)
    if (const double w = runningWeight(*term, t); w != 0.0) term->addDerivatives(data_, w, &hessian, out);
}

double Cost::terminal(const Vector& x_end) {
  data_.at(end_time_, x_end, zero_input_);
  double sum = 0.0;
  for (const auto& term : cost_->terms)
    if (term->terminalWeight() != 0.0) sum += term->terminalWeight() * term->value(data_);
  return sum;
}

Vector Cost::terminalGradient(const Vector& x_end) {
  data_.at(end_time_, x_end, zero_input_);
  scratch_.lx.setZero(model_.numState());
  scratch_.lu.setZero(model_.numInput());
  for (const auto& term : cost_->terms)
    if (term->terminalWeight() != 0.0) term->addDerivatives(data_, term->terminalWeight(), nullptr, scratch_);
  return scratch_.lx;
}

Matrix Cost::terminalHessian(const Vector& x_end, Hessian hessian) {
  data_.at(end_time_, x_end, zero_input_);
  CostDerivatives out;
  out.reset(model_.numState(), model_.numInput());
  for (const auto& term : cost_->terms)
    if (term->terminalWeight() != 0.0) term->addDerivatives(data_, term->terminalWeight(), &hessian, out);
  return out.lxx;
}

void Cost::runningTerms(double t, const Vector& x, const Vector& u, Eigen::Ref<Vector> values) {
  data_.at(t, x, u);
  for (int k = 0; k < numTerms(); ++k) {
    const CostTerm& term = *cost_->terms[k];
    const double w = runningWeight(term, t);
    values[k] = w != 0.0 ? w * term.value(data_) : 0.0;
  }
}

void Cost::terminalTerms(const Vector& x_end, Eigen::Ref<Vector> values) {
  data_.at(end_time_, x_end, zero_input_);
  for (int k = 0; k < numTerms(); ++k) {
    const CostTerm& term = *cost_->terms[k];
    values[k] = term.terminalWeight() != 0.0 ? term.terminalWeight() * term.value(data_) : 0.0;
  }
}

}  // namespace marionette_morph
