// The Newton systems of an implicit (BDF) Riccati integration, solved in O(n^3).
//
// A Riccati equation P' = -(A'P + PA - (PB + S) R^-1 (B'P + S') + Q) has, with respect
// to P, the Jacobian E -> -(Acl' E + E Acl), Acl = A - B R^-1 (B'P + S') (the closed
// loop). BDF's Newton matrix I - gamma J is then the Lyapunov operator
//   E -> Xg' E + E Xg,   Xg = I/2 + gamma Acl,
// which one real Schur decomposition Acl = U T U' turns into a quasi-triangular
// Sylvester equation for every gamma (Bartels and Stewart, Comm. ACM 15(9), 1972):
// O(n^3) per solve, where a dense LU of the packed Newton matrix (n(n+1)/2 unknowns)
// costs O(n^6) to factor: for the puppet's 80 states 3240 unknowns, out of reach.
// ROS-free.
#pragma once

#include <Eigen/Eigenvalues>
#include <vector>

#include "marionette_morph/core/types.hpp"

namespace marionette_morph {

class LyapunovNewtonSolver {
 public:
  /// Decomposes acl = U T U' (real Schur; T quasi-upper-triangular with 1x1 and 2x2
  /// diagonal blocks). False if the decomposition does not converge (or acl is not finite).
  bool factor(const Matrix& acl);
  /// Solves (I/2 + gamma Acl)' X + X (I/2 + gamma Acl) = C for X, in place (C and X
  /// symmetric n x n). False where the operator is singular (1 + gamma (l_i + l_j) = 0
  /// for eigenvalues l_i, l_j of Acl, to round-off).
  bool solveLyapunov(double gamma, Matrix& c);
  /// Solves (I + gamma Acl') x = c for x, in place (n).
  bool solveShiftedTranspose(double gamma, Vector& c);
  int size() const { return static_cast<int>(u_.rows()); }

 private:
  Eigen::RealSchur<Matrix> schur_;
  Matrix u_, t_;              // Acl = U T U'
  std::vector<int> blocks_;   // start of each diagonal block of T, then n
  Matrix tg_, work_, rhs_;    // workspaces
  Vector z_;
};

}  // namespace marionette_morph
