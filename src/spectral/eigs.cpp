#include "gfm/spectral/eigs.h"

#include <Spectra/SymEigsSolver.h>
#include <omp.h>
#include <Eigen/Eigenvalues>
#include <Eigen/OrderingMethods>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <memory>
#include <random>
#include <sstream>
#include <vector>

#include "gfm/spectral/sparse_ldlt.h"
#include "gfm/util/error.h"
#include "util/text.h"
#include "util/threads.h"

namespace gfm {

namespace {

// y = M^1/2 (W - sigma M)^-1 M^1/2 x: the shift-invert operator of S = M^-1/2 W M^-1/2.
// Its eigenvalues are nu = 1 / (lambda - sigma). W - sigma M is factorized as L D L^T
// (supernodal, gfm/spectral/sparse_ldlt.h), which also serves shifts inside the spectrum,
// where it is indefinite: by Sylvester's law of inertia the number of negative pivots in D is
// the number of eigenvalues below sigma. There is no pivoting: a near-zero pivot gives a poor
// operator or a wrong count, which the count and residual checks downstream turn into a
// failed attempt. W and mass come already permuted by a fill-reducing ordering, W with its
// whole diagonal stored; one symbolic analysis of that pattern serves every shift.
class ShiftInvertOp {
 public:
  using Scalar = double;
  // count_only: the factorization is made for its inertia only and L is not kept (no perform_op).
  ShiftInvertOp(const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass, double sigma,
                const std::shared_ptr<const LdltPattern>& pattern, bool count_only = false)
      : sqrt_mass_(mass.cwiseSqrt()), tmp_(mass.size()), ldlt_(pattern) {
    Eigen::SparseMatrix<double> K = W;
    for (int i = 0; i < K.rows(); ++i) K.coeffRef(i, i) -= sigma * mass(i);
    if (!ldlt_.factorize(K, !count_only)) return;
    below_ = ldlt_.negative_pivots();
    ok_ = true;
  }
  bool ok() const { return ok_; }
  int eigenvalues_below_shift() const { return below_; }
  Eigen::Index rows() const { return sqrt_mass_.size(); }
  Eigen::Index cols() const { return sqrt_mass_.size(); }
  void perform_op(const double* x_in, double* y_out) const {
    Eigen::Map<const Eigen::VectorXd> x(x_in, rows());
    Eigen::Map<Eigen::VectorXd> y(y_out, rows());
    tmp_ = sqrt_mass_.cwiseProduct(x);
    ldlt_.solve_in_place(tmp_);
    y = sqrt_mass_.cwiseProduct(tmp_);
  }

 private:
  Eigen::VectorXd sqrt_mass_;
  mutable Eigen::VectorXd tmp_;
  SparseLdlt ldlt_;
  int below_ = -1;
  bool ok_ = false;
};

// W with every diagonal entry stored (explicit zeros where W has none), so that W - sigma M
// keeps W's pattern: a sparse sum keeps the union of its terms' patterns, zeros included.
Eigen::SparseMatrix<double> with_whole_diagonal(const Eigen::SparseMatrix<double>& W) {
  Eigen::SparseMatrix<double> I(W.rows(), W.cols());
  I.setIdentity();
  Eigen::SparseMatrix<double> out = W + 0.0 * I;
  out.makeCompressed();
  return out;
}

enum class Wanted { above, nearest };

// Lanczos on op: the nev eigenpairs of S just above op's shift sigma (Wanted::above: the
// largest nu > 0) or nearest to it (Wanted::nearest: the largest |nu|). start: the initial
// vector (empty: Spectra's default). Returns false (with the reason in why) when Lanczos does
// not converge, or when Wanted::above finds an eigenvalue below the shift. lambda ascending, Y (n by nev) the matching
// orthonormal eigenvectors of S.
bool lanczos(ShiftInvertOp& op, double sigma, Wanted wanted, int nev, int ncv, int restarts, double tol,
             const Eigen::VectorXd& start, Eigen::VectorXd& lambda, Eigen::MatrixXd& Y, std::string& why) {
  Spectra::SymEigsSolver<ShiftInvertOp> solver(op, nev, ncv);
  if (start.size() > 0)
    solver.init(start.data());
  else
    solver.init();
  const auto rule = wanted == Wanted::above ? Spectra::SortRule::LargestAlge : Spectra::SortRule::LargestMagn;
  solver.compute(rule, restarts, tol, rule);
  if (solver.info() != Spectra::CompInfo::Successful) {
    std::ostringstream s;
    s << "shift " << sigma << ", ncv " << ncv << ": not converged after " << solver.num_iterations() << " restarts";
    why = s.str();
    return false;
  }
  const Eigen::VectorXd nu = solver.eigenvalues();
  if (wanted == Wanted::above && !(nu.array() > 0).all()) {
    why = "shift " + format_number(sigma) + ": a wanted eigenvalue lies below the shift";
    return false;
  }
  // Ascending lambda = sigma + 1 / nu.
  const Eigen::VectorXd l = (sigma + nu.array().inverse()).matrix();
  std::vector<int> order(static_cast<std::size_t>(nev));
  for (int j = 0; j < nev; ++j) order[static_cast<std::size_t>(j)] = j;
  std::sort(order.begin(), order.end(), [&](int a, int b) { return l(a) < l(b); });
  const Eigen::MatrixXd V = solver.eigenvectors();
  lambda.resize(nev);
  Y.resize(V.rows(), nev);
  for (int j = 0; j < nev; ++j) {
    lambda(j) = l(order[static_cast<std::size_t>(j)]);
    Y.col(j) = V.col(order[static_cast<std::size_t>(j)]);
  }
  return true;
}

// Krylov dimension for nev wanted eigenpairs.
int default_ncv(int nev, int n) { return std::min(n, std::max(2 * nev + 1, nev + 30)); }

// Eigenvector signs: the entry of largest magnitude is made positive.
void fix_signs(Basis& b) {
  for (int j = 0; j < b.size(); ++j) {
    Eigen::Index imax;
    b.evecs.col(j).cwiseAbs().maxCoeff(&imax);
    if (b.evecs(imax, j) < 0) b.evecs.col(j) *= -1.0;
  }
}

// The cuts of sliced_eigs: cut[0] = shift, then `slices` of them, evenly spaced up to `top`,
// which is aimed 5% above Weyl's estimate of lambda_{k-1} and then moved until the count below
// it is at least k and not much more (eigenvalues above lambda_{k-1} are found only to be
// dropped). below[i]: the number of eigenvalues below cut[i], from the inertia of a
// factorization at cut[i] (below[0] = 0). Returns false (reason in log) on failure.
bool place_cuts(const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass,
                const std::shared_ptr<const LdltPattern>& pattern, int k, int slices, double shift, int threads,
                std::vector<double>& cut, std::vector<int>& below, std::ostream& log) {
  const std::size_t s = static_cast<std::size_t>(slices);
  double top = 1.05 * 4 * M_PI * k / mass.sum();
  cut.assign(s + 1, 0.0);
  below.assign(s + 1, 0);
  for (int tries = 0;; ++tries) {
    cut[0] = shift;
    for (std::size_t i = 1; i <= s; ++i) cut[i] = top * static_cast<double>(i) / static_cast<double>(s);
    std::vector<int> counts(s + 1, -1);
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
    for (int j = 1; j <= slices; ++j) {
      const std::size_t u = static_cast<std::size_t>(j);
      try {
        const ShiftInvertOp at_cut(W, mass, cut[u], pattern, true);
        if (at_cut.ok()) counts[u] = at_cut.eigenvalues_below_shift();
      } catch (const std::exception&) {  // out of memory (the pattern matches by construction):
      }                                  // reported below as a failed factorization
    }
    for (std::size_t i = 1; i <= s; ++i) {
      below[i] = counts[i];
      if (below[i] < below[i - 1]) {
        log << " [slices: a factorization failed or the counts at the cuts are not increasing]";
        return false;
      }
    }
    const bool enough = below[s] >= k, tight = below[s] <= k + k / 4 + 8;
    if ((enough && tight) || (enough && tries == 4)) return true;
    if (tries == 4) {
      log << " [slices: only " << below[s] << " eigenvalues below " << top << "]";
      return false;
    }
    top *= 1.05 * k / std::max(1, below[s]);  // the count grows about linearly with lambda
  }
}

// The shift-invert operators of the pieces that hold wanted eigenpairs (keep[i] > 0), at
// their centres, factorized in parallel. Returns false (reason in log) when one fails, or when
// there are eigenvalues below the lowest piece's shift.
bool factorize_pieces(const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass,
                      const std::shared_ptr<const LdltPattern>& pattern, const std::vector<double>& centre,
                      const std::vector<int>& keep, int threads, std::vector<std::unique_ptr<ShiftInvertOp>>& ops,
                      std::ostream& log) {
  const int slices = static_cast<int>(keep.size());
  const std::size_t s = keep.size();
  ops.resize(s);
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
  for (int i = 0; i < slices; ++i) {
    const std::size_t u = static_cast<std::size_t>(i);
    if (keep[u] == 0) continue;
    try {
      ops[u] = std::make_unique<ShiftInvertOp>(W, mass, centre[u], pattern);
    } catch (const std::exception&) {
    }
  }
  for (std::size_t i = 0; i < s; ++i)
    if (keep[i] > 0 && !(ops[i] && ops[i]->ok())) {
      log << " [slices: the factorization at " << centre[i] << " failed]";
      return false;
    }
  if (keep[0] == 0) {  // a shift at or above the first cut: the lowest piece holds nothing
    log << " [slices: no eigenvalue between the shift " << centre[0] << " and the first cut]";
    return false;
  }
  if (ops[0]->eigenvalues_below_shift() != 0) {
    log << " [slices: eigenvalues below the shift " << centre[0] << "]";
    return false;
  }
  return true;
}

// Piece `piece` of sliced_eigs: the m eigenvalues of S in [lo, hi), by Lanczos on op (shift
// `centre`; the lowest piece wants the ones just above it, the others the ones nearest it);
// the lowest `keep` of them into lambda and Y. On failure, why holds the reason.
void solve_piece(ShiftInvertOp& op, std::size_t piece, double centre, double lo, double hi, int m, int keep, int n,
                 const EigsOptions& options, Eigen::VectorXd& lambda, Eigen::MatrixXd& Y, std::string& why) {
  // Every eigenvalue of the piece is computed, with a margin beyond it that lets its
  // outermost ones converge as fast as the rest; the ones inside [cut_i, cut_i+1) must
  // be exactly as many as the inertia says, so none is missed or found twice. Lanczos
  // finds the copies of an exactly repeated eigenvalue (symmetric meshes) only through
  // rounding and can miss one: then the piece is solved again with twice the margin
  // (from another start vector).
  for (int attempt = 0; attempt < 2; ++attempt) {
    const int nev = std::min(n - 1, m + (std::max(4, m / 8) << attempt));
    Eigen::VectorXd start;
    if (attempt > 0) {
      std::mt19937_64 rng(0x5eed + piece);
      std::uniform_real_distribution<double> uniform(-0.5, 0.5);
      start = Eigen::VectorXd::NullaryExpr(n, [&]() { return uniform(rng); });
    }
    Eigen::VectorXd l;
    Eigen::MatrixXd y;
    if (!lanczos(op, centre, piece == 0 ? Wanted::above : Wanted::nearest, nev, default_ncv(nev, n),
                 options.max_restarts, options.tol, start, l, y, why))
      continue;
    std::vector<int> inside;  // ascending, as l is
    for (int j = 0; j < nev; ++j)
      if (l(j) >= lo && l(j) < hi) inside.push_back(j);
    if (static_cast<int>(inside.size()) != m) {
      why =
          "found " + std::to_string(inside.size()) + " eigenvalues in the piece, its inertia says " + std::to_string(m);
      continue;
    }
    lambda.resize(keep);
    Y.resize(n, keep);
    for (int j = 0; j < keep; ++j) {
      lambda(j) = l(inside[static_cast<std::size_t>(j)]);
      Y.col(j) = y.col(inside[static_cast<std::size_t>(j)]);
    }
    why.clear();
    break;
  }
}

// The pieces' eigenvectors Y[i] (of S; piece i holds eigenpairs first[i] .. first[i+1]-1 of
// the k wanted) united, and made M-orthogonal to each other by a Rayleigh-Ritz step, into out.
// Returns false (reason in log) when the step fails.
bool unite_pieces(const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass, int k,
                  const std::vector<int>& first, const std::vector<Eigen::MatrixXd>& Y, Basis& out, std::ostream& log) {
  const int n = static_cast<int>(W.rows());
  // Union of the pieces, back to W phi = lambda M phi: phi = M^-1/2 y.
  Eigen::MatrixXd Phi(n, k);
  for (std::size_t u = 0; u < Y.size(); ++u)
    if (first[u + 1] > first[u]) Phi.middleCols(first[u], first[u + 1] - first[u]) = Y[u];
  Phi = mass.cwiseSqrt().cwiseInverse().asDiagonal() * Phi;
  // Rayleigh-Ritz: H x = theta G x with H = Phi^T W Phi, G = Phi^T M Phi (G ~ I).
  const Eigen::MatrixXd WPhi = W * Phi;
  Eigen::MatrixXd H = Phi.transpose() * WPhi;
  H = 0.5 * (H + H.transpose()).eval();
  Eigen::MatrixXd G = Phi.transpose() * mass.asDiagonal() * Phi;
  G = 0.5 * (G + G.transpose()).eval();
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> rr(H, G);
  if (rr.info() != Eigen::Success) {
    log << " [slices: Rayleigh-Ritz failed]";
    return false;
  }
  out.evals = rr.eigenvalues();
  out.evecs = Phi * rr.eigenvectors();
  return true;
}
// Spectrum slicing. The wanted part of the spectrum is cut at points b_1 < ... < b_s, the
// last one above lambda_{k-1}; piece 0 is [sigma, b_1), piece i is [b_i, b_i+1); `solved`
// receives the number of pieces that held wanted eigenpairs. Each piece is
// solved on its own, in parallel: piece 0 by shift-invert Lanczos from the shift below the
// spectrum, the others from a shift at their centre, where the piece's eigenvalues are the
// ones nearest the shift. A piece of m eigenpairs costs about m^2 #V in orthogonalization,
// so s pieces do about 1/s of the work of one solve, on up to s cores. The cuts follow
// Weyl's law for surfaces (lambda_j ~ 4 pi j / area); the inertia of each cut's
// factorization says exactly how many eigenvalues lie below it, so every piece knows how
// many eigenpairs it must find, and no eigenvalue can be missed or found twice. A
// Rayleigh-Ritz step on the union makes the pieces' vectors M-orthogonal to each other,
// which matters when two close eigenvalues fall on either side of a cut. Returns false
// (reason in log) on any failure.
bool sliced_eigs(const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass,
                 const std::shared_ptr<const LdltPattern>& pattern, int k, int slices, const EigsOptions& options,
                 Basis& out, int& solved, std::ostream& log) {
  const int n = static_cast<int>(W.rows());
  const std::size_t s = static_cast<std::size_t>(slices);
  const int threads = std::min(resolve_threads(options.threads), slices);
  std::vector<double> cut;
  std::vector<int> below;  // eigenvalues below each cut
  if (!place_cuts(W, mass, pattern, k, slices, options.shift, threads, cut, below, log)) return false;

  // Piece i holds the eigenpairs below[i] .. below[i+1]-1; `keep` of them are wanted.
  std::vector<std::unique_ptr<ShiftInvertOp>> ops;
  std::vector<double> centre(s);
  std::vector<int> keep(s);
  centre[0] = options.shift;
  for (std::size_t i = 1; i < s; ++i) centre[i] = 0.5 * (cut[i] + cut[i + 1]);
  for (std::size_t i = 0; i < s; ++i) keep[i] = std::min(below[i + 1], k) - std::min(below[i], k);
  if (!factorize_pieces(W, mass, pattern, centre, keep, threads, ops, log)) return false;

  std::vector<Eigen::VectorXd> lambda(s);
  std::vector<Eigen::MatrixXd> Y(s);
  std::vector<std::string> why(s);
  std::vector<char> ok(s, 1);
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
  for (int i = 0; i < slices; ++i) {
    const std::size_t u = static_cast<std::size_t>(i);
    const int m = below[u + 1] - below[u];  // the piece's eigenvalues
    if (keep[u] == 0) continue;
    try {
      solve_piece(*ops[u], u, centre[u], cut[u], cut[u + 1], m, keep[u], n, options, lambda[u], Y[u], why[u]);
      ok[u] = why[u].empty();
    } catch (const std::exception& e) {
      ok[u] = 0;
      why[u] = e.what();
    }
    ops[u].reset();
  }
  for (std::size_t i = 0; i < s; ++i)
    if (!ok[i]) {
      log << " [slice " << i << " of " << slices << ": " << why[i] << "]";
      return false;
    }
  std::vector<int> first(s + 1);
  for (std::size_t i = 0; i <= s; ++i) first[i] = std::min(below[i], k);
  if (!unite_pieces(W, mass, k, first, Y, out, log)) return false;
  solved = static_cast<int>(std::count_if(keep.begin(), keep.end(), [](int c) { return c > 0; }));
  return true;
}

}  // namespace

double orthonormality_error(const Basis& basis, const Eigen::VectorXd& mass) {
  const Eigen::MatrixXd G = basis.evecs.transpose() * mass.asDiagonal() * basis.evecs;
  return (G - Eigen::MatrixXd::Identity(G.rows(), G.cols())).cwiseAbs().maxCoeff();
}

double residual_error(const Basis& basis, const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass) {
  const Eigen::MatrixXd R = W * basis.evecs - mass.asDiagonal() * basis.evecs * basis.evals.asDiagonal();
  double worst = 0;
  for (int j = 0; j < basis.size(); ++j) {
    // The M^-1 norm of the residual, relative to the eigenvalue scale.
    const double r = std::sqrt((R.col(j).array().square() / mass.array()).sum());
    worst = std::max(worst, r / std::max(1.0, std::abs(basis.evals(j))));
  }
  return worst;
}

int eigs_slices(int k, const EigsOptions& options) {
  if (options.slices > 0) return std::min(options.slices, k);
  if (k < 30) return 1;
  return std::clamp(2 * ((k + 25) / 50), 2, 12);
}

Basis laplacian_eigs(const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass, int k,
                     const EigsOptions& options, EigsInfo* info) {
  const int n = static_cast<int>(W.rows());
  if (W.rows() != W.cols() || mass.size() != n)
    throw InputError("laplacian_eigs: W must be square and mass of the same size");
  if (k < 1 || k >= n)
    throw InputError("laplacian_eigs: k = " + std::to_string(k) + " must be in [1, #V) with #V = " + std::to_string(n));
  if (!(mass.array() > 0).all()) throw NumericalError("laplacian_eigs: the mass matrix has non-positive entries");
  if (!(options.shift < 0)) throw InputError("laplacian_eigs: the shift must be negative");

  // One fill-reducing ordering (AMD) serves every factorization: the problem is solved as
  // P W P^T, P mass, and the eigenvectors are permuted back.
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> to_original;  // P^-1
  Eigen::AMDOrdering<int>()(W, to_original);
  const Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> to_permuted = to_original.inverse();
  Eigen::SparseMatrix<double> Wp;
  Wp = W.twistedBy(to_permuted);
  Wp = with_whole_diagonal(Wp);
  const Eigen::VectorXd mass_p = to_permuted * mass;
  const auto pattern = std::make_shared<const LdltPattern>(Wp);

  std::ostringstream log;
  int made = 0;
  auto accept = [&](Basis& basis, const char* what, int slices) {
    basis.evecs = to_original * basis.evecs;
    fix_signs(basis);
    const double ortho = orthonormality_error(basis, mass);
    const double resid = residual_error(basis, W, mass);
    if (!(ortho < 1e-8) || !(resid < 1e-6)) {
      log << " [" << what << ": checks failed, orthonormality error " << ortho << ", residual " << resid << "]";
      return false;
    }
    if (info) {
      info->attempts = made;
      info->slices = slices;
      info->log = log.str();
    }
    return true;
  };

  // First, the sliced solve when k is large enough for it to pay.
  const int slices = eigs_slices(k, options);
  if (slices > 1 && options.ncv == 0) {
    ++made;
    Basis basis;
    int solved = 0;
    if (sliced_eigs(Wp, mass_p, pattern, k, slices, options, basis, solved, log) && accept(basis, "slices", solved))
      return basis;
    if (options.verbose) std::cerr << "laplacian_eigs: sliced solve failed," << log.str() << "\n";
  }

  // One shift-invert Lanczos run for all k, retried with a larger Krylov space and then a
  // different shift, each retry from a random start vector. Lanczos finds the copies of an
  // exactly repeated eigenvalue (symmetric meshes) only through rounding, and can miss one:
  // the k-th value found is then the (k+1)-th eigenvalue. The inertia of W - sigma M just
  // below the largest value found counts the eigenvalues below it, which must be exactly the
  // values found below it; a run that fails the count is retried.
  struct Attempt {
    double shift;
    int ncv;
    int restarts;
  };
  const int ncv0 = options.ncv > 0 ? options.ncv : std::max(2 * k + 1, k + 30);
  const Attempt attempts[] = {
      {options.shift, std::min(n, ncv0), options.max_restarts},
      {options.shift, std::min(n, std::max(3 * k, ncv0 + 40)), options.max_restarts * 5},
      {options.shift * 10, std::min(n, std::max(4 * k, ncv0 + 80)), options.max_restarts * 10},
  };
  int attempt_index = -1;
  for (const Attempt& at : attempts) {
    ++attempt_index;
    if (at.ncv <= k) continue;
    ++made;
    ShiftInvertOp op(Wp, mass_p, at.shift, pattern);
    if (!op.ok()) {
      log << " [shift " << at.shift << ": factorization of W - sigma M failed]";
      continue;
    }
    if (op.eigenvalues_below_shift() != 0) {
      log << " [shift " << at.shift << ": " << op.eigenvalues_below_shift()
          << " eigenvalues below the shift (W is not positive semi-definite)]";
      continue;
    }
    Basis basis;
    std::string why;
    Eigen::VectorXd start;
    if (attempt_index > 0) {
      std::mt19937_64 rng(0x0ece + static_cast<unsigned>(attempt_index));
      std::uniform_real_distribution<double> uniform(-0.5, 0.5);
      start = Eigen::VectorXd::NullaryExpr(n, [&]() { return uniform(rng); });
    }
    if (!lanczos(op, at.shift, Wanted::above, k, at.ncv, at.restarts, options.tol, start, basis.evals, basis.evecs,
                 why)) {
      log << " [" << why << "]";
      if (options.verbose) std::cerr << "laplacian_eigs: attempt failed," << log.str() << "\n";
      continue;
    }
    {
      const double top = basis.evals(k - 1);
      const double below_top = top - 1e-6 * std::max(1.0, std::abs(top));
      const int found = static_cast<int>((basis.evals.array() < below_top).count());
      const ShiftInvertOp check(Wp, mass_p, below_top, pattern, true);
      if (!check.ok() || check.eigenvalues_below_shift() != found) {
        log << " [shift " << at.shift << ", ncv " << at.ncv << ": found " << found << " eigenvalues below " << below_top
            << ", its inertia says " << (check.ok() ? check.eigenvalues_below_shift() : -1) << "]";
        if (options.verbose) std::cerr << "laplacian_eigs: attempt failed," << log.str() << "\n";
        continue;
      }
    }
    basis.evecs = mass_p.cwiseSqrt().cwiseInverse().asDiagonal() * basis.evecs;
    std::ostringstream what;
    what << "shift " << at.shift << ", ncv " << at.ncv;
    if (accept(basis, what.str().c_str(), 1)) return basis;
  }
  throw NumericalError("laplacian_eigs: the eigen-solve for k = " + std::to_string(k) + " on " + std::to_string(n) +
                       " vertices failed:" + log.str());
}

}  // namespace gfm
