// LU factorization with partial pivoting of a small dense matrix (a few to a
// few dozen rows), and solves, in plain column-oriented loops that the compiler
// vectorizes. At these sizes Eigen's blocked PartialPivLU and its triangular solves
// spend most of their time in panel and dispatch machinery (a 36 x 36 solve took
// ~9000 instructions for ~1300 multiply-adds); used for CVODES' Newton matrices and
// the dynamics' KKT systems, both factorized once and solved many times.
#pragma once

#include <cmath>
#include <utility>
#include <vector>

#include "marionette_morph/core/types.hpp"

namespace marionette_morph {

class SmallLu {
 public:
  /// Factorizes a (square) as P a = L U; false if a pivot is exactly zero.
  bool compute(const Eigen::Ref<const Matrix>& a) {
    const int n = static_cast<int>(a.rows());
    lu_ = a;
    pivot_.resize(n);
    double* m = lu_.data();
    for (int k = 0; k < n; ++k) {
      double* __restrict col_k = m + static_cast<size_t>(k) * n;
      int p = k;
      for (int i = k + 1; i < n; ++i)
        if (std::abs(col_k[i]) > std::abs(col_k[p])) p = i;
      pivot_[k] = p;
      if (col_k[p] == 0.0) return false;
      if (p != k)
        for (int j = 0; j < n; ++j) std::swap(m[static_cast<size_t>(j) * n + k], m[static_cast<size_t>(j) * n + p]);
      const double inv = 1.0 / col_k[k];
      for (int i = k + 1; i < n; ++i) col_k[i] *= inv;
      for (int j = k + 1; j < n; ++j) {  // trailing update, one column at a time
        double* __restrict col_j = m + static_cast<size_t>(j) * n;
        const double f = col_j[k];
        if (f != 0.0)
          for (int i = k + 1; i < n; ++i) col_j[i] -= f * col_k[i];
      }
    }
    return true;
  }

  /// b := a^-1 b. The triangular solves take four columns at a time: one pass over the
  /// rows below (or above) a 4 x 4 diagonal block updates them with all four unknowns
  /// (a column at a time, the loop set-up cost more than the arithmetic at these sizes:
  /// a 44 x 44 solve 6770 -> 3060 instructions, the arm morph -5.6 %). (Four columns at
  /// a time in the factorization's trailing update measured slower: +2.4 % with adjacent
  /// columns, +0.6 % with the columns of nonzero pivot-row entries gathered.)
  void solveInPlace(double* __restrict b) const {
    const int n = static_cast<int>(lu_.rows());
    const double* __restrict m = lu_.data();
    auto col = [&](int j) { return m + static_cast<size_t>(j) * n; };
    for (int k = 0; k < n; ++k)
      if (pivot_[k] != k) std::swap(b[k], b[pivot_[k]]);
    int j = 0;
    for (; j + 4 <= n; j += 4) {  // L (unit diagonal): block rows j .. j + 3, then below
      const double* __restrict c0 = col(j);
      const double* __restrict c1 = col(j + 1);
      const double* __restrict c2 = col(j + 2);
      const double* __restrict c3 = col(j + 3);
      const double x0 = b[j];
      const double x1 = b[j + 1] - c0[j + 1] * x0;
      const double x2 = b[j + 2] - c0[j + 2] * x0 - c1[j + 2] * x1;
      const double x3 = b[j + 3] - c0[j + 3] * x0 - c1[j + 3] * x1 - c2[j + 3] * x2;
      b[j + 1] = x1;
      b[j + 2] = x2;
      b[j + 3] = x3;
      for (int i = j + 4; i < n; ++i) b[i] -= c0[i] * x0 + c1[i] * x1 + c2[i] * x2 + c3[i] * x3;
    }
    for (; j < n; ++j) {
      const double x = b[j];
      const double* __restrict c = col(j);
      for (int i = j + 1; i < n; ++i) b[i] -= c[i] * x;
    }
    j = n - 1;
    for (; j >= 3; j -= 4) {  // U: block rows j - 3 .. j, then above
      const double* __restrict c3 = col(j);
      const double* __restrict c2 = col(j - 1);
      const double* __restrict c1 = col(j - 2);
      const double* __restrict c0 = col(j - 3);
      const double x3 = b[j] / c3[j];
      const double x2 = (b[j - 1] - c3[j - 1] * x3) / c2[j - 1];
      const double x1 = (b[j - 2] - c3[j - 2] * x3 - c2[j - 2] * x2) / c1[j - 2];
      const double x0 = (b[j - 3] - c3[j - 3] * x3 - c2[j - 3] * x2 - c1[j - 3] * x1) / c0[j - 3];
      b[j] = x3;
      b[j - 1] = x2;
      b[j - 2] = x1;
      b[j - 3] = x0;
      for (int i = 0; i < j - 3; ++i) b[i] -= c0[i] * x0 + c1[i] * x1 + c2[i] * x2 + c3[i] * x3;
    }
    for (; j >= 0; --j) {
      const double* __restrict c = col(j);
      const double x = b[j] /= c[j];
      for (int i = 0; i < j; ++i) b[i] -= c[i] * x;
    }
  }
  void solveInPlace(Eigen::Ref<Vector> b) const { solveInPlace(b.data()); }
  /// b := a^-1 b for a block of right-hand sides: column by column for small a,
  /// Eigen's blocked triangular solves (matrix-matrix kernels) from 16 rows on.
  void solveInPlace(Matrix& b) const {
    const int n = static_cast<int>(lu_.rows());
    if (n < 16) {
      for (int c = 0; c < b.cols(); ++c) solveInPlace(b.col(c).data());
      return;
    }
    for (int k = 0; k < n; ++k)
      if (pivot_[k] != k) b.row(k).swap(b.row(pivot_[k]));
    lu_.triangularView<Eigen::UnitLower>().solveInPlace(b);
    lu_.triangularView<Eigen::Upper>().solveInPlace(b);
  }

  /// b := a^-T b (a' = U' L' P: U' y = b, L' z = y, b = P' z). For the occasional
  /// transposed system (a gradient through the KKT matrix), so Eigen's triangular solves.
  void solveTransposeInPlace(Eigen::Ref<Vector> b) const {
    lu_.triangularView<Eigen::Upper>().transpose().solveInPlace(b);
    lu_.triangularView<Eigen::UnitLower>().transpose().solveInPlace(b);
    for (int k = static_cast<int>(pivot_.size()) - 1; k >= 0; --k)
      if (pivot_[k] != k) std::swap(b[k], b[pivot_[k]]);
  }

  /// The factors: L below the diagonal (unit diagonal implied), U on and above it.
  const Matrix& matrixLU() const { return lu_; }

 private:
  Matrix lu_;
  std::vector<int> pivot_;
};

}  // namespace marionette_morph
