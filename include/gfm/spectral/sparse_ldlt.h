// Supernodal sparse L D L^T factorization of a symmetric matrix, without pivoting: the solver
// behind the shift-invert operator of laplacian_eigs.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <memory>
#include <vector>
#include "gfm/util/error.h"

namespace gfm {

// The symbolic part of the factorization of every symmetric n by n matrix with one pattern:
// the columns reordered along a postorder of the elimination tree, grouped into supernodes
// (runs of consecutive columns whose factor columns share one row structure below the run,
// stored as one dense block), and each supernode's rows below it. Only the lower triangle of
// the pattern is read (a matrix with only its upper triangle stored is refused); the diagonal
// counts as present. No fill-reducing ordering is applied:
// pass a matrix that is already ordered (for example by AMD). Immutable once built, so one
// pattern serves factorizations in several threads at once.
class LdltPattern {
 public:
  explicit LdltPattern(const Eigen::SparseMatrix<double>& A);

  int size() const { return n_; }
  int supernodes() const { return static_cast<int>(first_.size()) - 1; }
  // Entries of the dense blocks (each block is its rows by its columns; the diagonal, where D is
  // kept in the factorization, and the unused upper triangle of a block's first rows included).
  Eigen::Index stored_entries() const { return offset_.back(); }
  // Non-zeros of L below its diagonal, as the elimination tree gives them (before supernodes
  // add explicit zeros).
  Eigen::Index factor_nonzeros() const { return factor_nonzeros_; }

 private:
  friend class SparseLdlt;
  int n_ = 0;
  Eigen::Index factor_nonzeros_ = 0;
  std::vector<int> to_new_, to_old_;       // the postorder: new index of old column, and back
  std::vector<int> first_;                 // supernode s holds columns first_[s] .. first_[s+1]-1
  std::vector<Eigen::Index> below_start_;  // rows of s below its columns: below_[below_start_[s] ..]
  std::vector<int> below_;                 // ascending, in the new numbering
  std::vector<Eigen::Index> offset_;       // block of s at values[offset_[s]], column-major
  Eigen::Index tallest_ = 0;               // rows of the tallest block (a solve's work vector)
  std::vector<int> children_;              // child supernodes of s in the supernodal tree
  // A's lower triangle, renumbered: column c (new) holds rows entry_row_[entry_start_[c] ..] with
  // the values at A.valuePtr()[entry_source_[...]]; the pattern of A is kept to check it.
  std::vector<Eigen::Index> entry_start_, entry_source_;
  std::vector<int> entry_row_;
  std::vector<Eigen::Index> outer_;
  std::vector<int> inner_;
};

// L D L^T = A for one matrix A of the pattern's, L unit lower triangular, D diagonal. There is
// no pivoting: it suits positive definite matrices and shifted ones whose pivots stay away from
// zero; factorize reports a zero or non-finite pivot. By Sylvester's law of inertia the number of
// negative pivots is the number of negative eigenvalues of A.
class SparseLdlt {
 public:
  explicit SparseLdlt(std::shared_ptr<const LdltPattern> pattern);

  // A must have the pattern's exact sparsity structure (compressed); throws InputError
  // otherwise. Returns false on a zero or non-finite pivot (the factor is then unusable).
  // keep_factor = false keeps only the pivots (for the inertia), not L: no memory for L, and
  // solve_in_place throws.
  bool factorize(const Eigen::SparseMatrix<double>& A, bool keep_factor = true);
  bool ok() const { return ok_; }
  int negative_pivots() const { return negative_; }
  const Eigen::VectorXd& pivots() const { return d_; }  // D, in the pattern's (postorder) numbering

  // x := A^-1 x, x of length n. Not thread-safe on one object (it uses a work vector).
  void solve_in_place(double* x) const;
  void solve_in_place(Eigen::Ref<Eigen::VectorXd> x) const { solve_in_place(x.data()); }

 private:
  std::shared_ptr<const LdltPattern> p_;
  std::vector<double> values_;  // the supernodes' blocks of L
  Eigen::VectorXd d_;
  mutable Eigen::VectorXd work_, gather_;
  int negative_ = 0;
  bool ok_ = false, solvable_ = false;
};

}  // namespace gfm
