// First and second derivatives of the marionette dynamics.
//
// f's only nonlinear rows are the dynamic accelerations y = (q_dyn_ddot, lambda),
// defined implicitly by r(y, z) = 0 with z = (q, qdot, u) and r linear in y:
//   dy/dz = -K^-1 dr/dz,   K = dr/dy (the KKT matrix).
// dr/dz comes from forward-mode dual numbers, a chunk of directions per pass.
#include "marionette_morph/core/model.hpp"

#include <unsupported/Eigen/AutoDiff>

#include "residual.hpp"

namespace marionette_morph {
namespace detail {
void solveAccelerations(const Model& model, ModelData& data, const Vector& x, const Vector& u);
}

namespace {
constexpr int kChunk = 16;
using Dual = Eigen::AutoDiffScalar<Eigen::Matrix<double, kChunk, 1>>;
using DualVector = Eigen::Matrix<Dual, Eigen::Dynamic, 1>;

DualVector constant(const Vector& v) {
  DualVector d(v.size());
  for (int i = 0; i < v.size(); ++i) d[i] = Dual(v[i], Eigen::Matrix<double, kChunk, 1>::Zero());
  return d;
}
}  // namespace

void computeDynamicsDerivatives(const Model& model, ModelData& data, const Vector& x, const Vector& u) {
  const int nq = model.numConfiguration(), nd = model.numDynamic(), ns = model.numStrings();
  const int nx = model.numState(), nu = model.numInput(), nz = nx + nu;
  computeDynamics(model, data, x, u);  // also factorizes K and solves y
  DualVector q = constant(x.head(nq)), qd = constant(x.tail(nq)), qdd(nq), lambda = constant(data.multipliers);
  for (int i = 0; i < nd; ++i) qdd[i] = Dual(data.acc_mult[i], Eigen::Matrix<double, kChunk, 1>::Zero());
  for (int i = 0; i < nu; ++i) qdd[nd + i] = Dual(u[i], Eigen::Matrix<double, kChunk, 1>::Zero());
  auto seedOf = [&](int j) -> Dual& {  // the dual variable of direction j in z
    if (j < nq) return q[j];
    if (j < nx) return qd[j - nq];
    return qdd[nd + j - nx];
  };
  DualVector r;
  for (int first = 0; first < nz; first += kChunk) {
    const int count = std::min(kChunk, nz - first);
    for (int c = 0; c < count; ++c) seedOf(first + c).derivatives()[c] = 1.0;
    detail::inverseDynamicsResidual<Dual>(model, q, qd, qdd, lambda, r);
    for (int row = 0; row < nd + ns; ++row)
      data.residual_jacobian.block(row, first, 1, count) = r[row].derivatives().head(count).transpose();
    for (int c = 0; c < count; ++c) seedOf(first + c).derivatives()[c] = 0.0;
  }
  const Matrix dy_dz = -data.kkt_lu.solve(data.residual_jacobian);
  data.A.setZero();
  data.B.setZero();
  data.A.topRightCorner(nq, nq).setIdentity();
  data.A.block(nq, 0, nd, nx) = dy_dz.topLeftCorner(nd, nx);
  data.B.block(nq, 0, nd, nu) = dy_dz.block(0, nx, nd, nu);
  data.B.bottomRows(nu).setIdentity();
}

void computeDynamicsSecondDerivatives(const Model& model, ModelData& data, const Vector& x,
                                      const Vector& u, const Vector& costate) {
  const int nq = model.numConfiguration(), nd = model.numDynamic();
  const int nx = model.numState();
  // Gradient of costate' f: only the q_dyn_ddot rows of f are nonlinear.
  const Vector p_acc = costate.segment(nq, nd);
  Vector xp = x;
  for (int j = 0; j < nx; ++j) {
    const double h = 1e-5 * (1.0 + std::abs(x[j]));
    xp[j] = x[j] + h;
    computeDynamicsDerivatives(model, data, xp, u);
    const Vector gx_plus = data.A.middleRows(nq, nd).transpose() * p_acc;
    const Vector gu_plus = data.B.middleRows(nq, nd).transpose() * p_acc;
    xp[j] = x[j] - h;
    computeDynamicsDerivatives(model, data, xp, u);
    data.hess_xx.col(j) = (gx_plus - data.A.middleRows(nq, nd).transpose() * p_acc) / (2 * h);
    data.hess_xu.row(j) = ((gu_plus - data.B.middleRows(nq, nd).transpose() * p_acc) / (2 * h)).transpose();
    xp[j] = x[j];
  }
  data.hess_xx = 0.5 * (data.hess_xx + data.hess_xx.transpose()).eval();
  data.hess_uu.setZero();  // f is affine in u
  computeDynamicsDerivatives(model, data, x, u);  // leave data consistent with (x, u)
}

}  // namespace marionette_morph
