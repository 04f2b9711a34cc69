#include "gfm/fmaps/fmap.h"

#include <Eigen/Cholesky>
#include <cmath>
#include <cstdio>
#include <string>

#include "gfm/util/error.h"

namespace gfm {

namespace {

double squared_norms(const std::vector<Eigen::MatrixXd>& ops) {
  double s = 0;
  for (const auto& op : ops) s += op.squaredNorm();
  return s;
}

}  // namespace

double iterative_orientation_bytes(Eigen::Index k1, Eigen::Index k2, Eigen::Index d) {
  const double a = double(k1), b = double(k2), n = double(d);
  // The row blocks' factors, the stacked operators and the two stacked products, and the
  // iteration's half-dozen k2 by k1 matrices.
  return 8.0 * (b * a * a + 3 * n * a * a + 2 * n * b * b + 4 * n * a * b + 8 * a * b + 2 * a * a + b * b);
}

// The normal equations' operator H(C) (fmap.h), its row-block preconditioner and a
// preconditioned conjugate-gradient solve, for the iterative path.
class OrientedFmap::System {
 public:
  System(const Eigen::MatrixXd& A, const Eigen::VectorXd& mu1, const Eigen::VectorXd& mu2, double lambda,
         const std::vector<Eigen::MatrixXd>& P, const std::vector<Eigen::MatrixXd>& Q, double w)
      : k1_(A.rows()), k2_(static_cast<Eigen::Index>(Q[0].rows())), d_(static_cast<Eigen::Index>(P.size())), w_(w) {
    const double bytes = iterative_orientation_bytes(k1_, k2_, d_);
    if (bytes > kIterativeOrientationCap) {
      char msg[256];
      std::snprintf(msg, sizeof msg,
                    "the orientation term's solve at k = %ld by %ld with %ld operators would need %.1f GiB, over "
                    "the cap of %.0f GiB: use a smaller k or fewer orientation descriptors, or turn the term off",
                    static_cast<long>(k2_), static_cast<long>(k1_), static_cast<long>(d_), bytes / (1 << 30),
                    kIterativeOrientationCap / (1 << 30));
      throw InputError(msg);
    }
    Gw_ = A * A.transpose();
    ridge_unit_ = std::max(Gw_.trace() / double(k1_), 1.0) * RegularizedFmap<double>::kRidge;
    QQw_ = Eigen::MatrixXd::Zero(k2_, k2_);
    Pcat_.resize(k1_, 2 * d_ * k1_);
    Qwide_.resize(k2_, 2 * d_ * k2_);
    sym_.resize(k1_ * k1_, d_);
    qdiag_.resize(d_, k2_);
    for (Eigen::Index f = 0; f < d_; ++f) {
      const Eigen::MatrixXd& p = P[static_cast<size_t>(f)];
      const Eigen::MatrixXd& q = Q[static_cast<size_t>(f)];
      Gw_.noalias() += w * p * p.transpose();
      QQw_.noalias() += w * q.transpose() * q;
      Pcat_.middleCols(f * k1_, k1_) = p;
      Pcat_.middleCols((d_ + f) * k1_, k1_) = p.transpose();
      Qwide_.middleCols(f * k2_, k2_) = q.transpose();
      Qwide_.middleCols((d_ + f) * k2_, k2_) = q;
      const Eigen::MatrixXd ps = p + p.transpose();
      sym_.col(f) = Eigen::Map<const Eigen::VectorXd>(ps.data(), k1_ * k1_);
      qdiag_.row(f) = q.diagonal().transpose();
    }
    D_.resize(k2_, k1_);
    for (Eigen::Index j = 0; j < k1_; ++j)
      for (Eigen::Index i = 0; i < k2_; ++i) D_(i, j) = lambda * (mu1(j) - mu2(i)) * (mu1(j) - mu2(i));
    // Row i's block acts on the row vector c_i: c_i -> c_i M_i with
    // M_i = A A^T + w sum P P^T + w (Q^T Q)_ii I + diag(lambda D_i.) - w sum_f Q_f(i, i) (P_f + P_f^T).
    blocks_.resize(static_cast<size_t>(k2_));
  }

  // Factorizes the row blocks with the given ridge; false when one of them is singular.
  bool factorize(double ridge) {
    ridge_ = ridge;
    bool ok = true;
    for (Eigen::Index i = 0; i < k2_; ++i) {
      const Eigen::VectorXd cross = sym_ * qdiag_.col(i);  // vec(sum_f Q_f(i, i) (P_f + P_f^T))
      Eigen::MatrixXd Mi = Gw_ - w_ * Eigen::Map<const Eigen::MatrixXd>(cross.data(), k1_, k1_);
      Mi.diagonal().array() += QQw_(i, i) + ridge;
      Mi.diagonal() += D_.row(i).transpose();
      auto& llt = blocks_[static_cast<size_t>(i)];
      llt.compute(Mi);
      if (llt.info() != Eigen::Success) return false;
      const Eigen::VectorXd diag = llt.matrixLLT().diagonal();
      if (diag.minCoeff() * diag.minCoeff() <= diag.maxCoeff() * diag.maxCoeff() * RegularizedFmap<double>::kSingular)
        ok = false;
    }
    return ok;
  }
  double ridge_unit() const { return ridge_unit_; }

  Eigen::MatrixXd apply(const Eigen::MatrixXd& C) const {
    Eigen::MatrixXd Y = C * Gw_;
    Y.noalias() += QQw_ * C;
    Y += D_.cwiseProduct(C) + ridge_ * C;
    // sum_f Q_f^T (C P_f) + Q_f (C P_f^T): the products C P_f, C P_f^T side by side, restacked
    // one above the other, times the operators side by side.
    const Eigen::MatrixXd T = C * Pcat_;
    Eigen::MatrixXd stacked(2 * d_ * k2_, k1_);
    for (Eigen::Index f = 0; f < 2 * d_; ++f) stacked.middleRows(f * k2_, k2_) = T.middleCols(f * k1_, k1_);
    Y.noalias() -= w_ * Qwide_ * stacked;
    return Y;
  }

  Eigen::MatrixXd precondition(const Eigen::MatrixXd& R) const {
    Eigen::MatrixXd Z(k2_, k1_);
    for (Eigen::Index i = 0; i < k2_; ++i)
      Z.row(i) = blocks_[static_cast<size_t>(i)].solve(R.row(i).transpose()).transpose();
    return Z;
  }

  // Solves H(X) = Rhs; returns the iterations, or -1 when the relative residual did not reach
  // the tolerance (the true residual, checked at the end).
  int solve(const Eigen::MatrixXd& rhs, Eigen::MatrixXd& X) const {
    const double bnorm = rhs.norm();
    X = Eigen::MatrixXd::Zero(k2_, k1_);
    if (bnorm == 0) return 0;
    const double tol = 1e-12 * bnorm;
    const int max_iterations = static_cast<int>(std::max<Eigen::Index>(500, 2 * k1_ * k2_ / 10));
    X = precondition(rhs);
    Eigen::MatrixXd r = rhs - apply(X), z = precondition(r), p = z;
    double rz = (r.array() * z.array()).sum();
    int it = 0;
    for (; it < max_iterations && r.norm() > tol; ++it) {
      const Eigen::MatrixXd Hp = apply(p);
      const double pHp = (p.array() * Hp.array()).sum();
      if (!(pHp > 0)) return -1;  // not positive definite along p
      const double alpha = rz / pHp;
      X += alpha * p;
      r -= alpha * Hp;
      z = precondition(r);
      const double rz_next = (r.array() * z.array()).sum();
      p = z + (rz_next / rz) * p;
      rz = rz_next;
    }
    return (rhs - apply(X)).norm() <= 10 * tol ? std::max(it, 1) : -1;
  }

 private:
  Eigen::Index k1_, k2_, d_;
  double w_, ridge_ = 0, ridge_unit_ = 0;
  Eigen::MatrixXd Gw_, QQw_, D_, Pcat_, Qwide_, sym_, qdiag_;
  std::vector<Eigen::LLT<Eigen::MatrixXd>> blocks_;
};

double orientation_weight_scale(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                const std::vector<Eigen::MatrixXd>& P, const std::vector<Eigen::MatrixXd>& Q) {
  const double ops = squared_norms(P) + squared_norms(Q);
  return ops > 0 ? (A.squaredNorm() + B.squaredNorm()) / ops : 0.0;
}

const Eigen::MatrixXd& OrientedFmap::forward(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                             const Eigen::VectorXd& mu1, const Eigen::VectorXd& mu2,
                                             const std::vector<Eigen::MatrixXd>& P,
                                             const std::vector<Eigen::MatrixXd>& Q) {
  const Eigen::Index k1 = A.rows(), k2 = B.rows(), n = k1 * k2;
  if (A.cols() != B.cols()) throw InputError("OrientedFmap: A and B need the same number of columns");
  if (mu1.size() != k1 || mu2.size() != k2)
    throw InputError("OrientedFmap: eigenvalue counts must match the rows of A and B");
  if (P.size() != Q.size()) throw InputError("OrientedFmap: one operator per descriptor on each shape");
  if (!(weight >= 0)) throw InputError("OrientedFmap: the weight must be non-negative");
  for (size_t f = 0; f < P.size(); ++f)
    if (P[f].rows() != k1 || P[f].cols() != k1 || Q[f].rows() != k2 || Q[f].cols() != k2)
      throw InputError("OrientedFmap: operators must be k1 by k1 and k2 by k2");
  norms_ = A.squaredNorm() + B.squaredNorm();
  op_norms_ = squared_norms(P) + squared_norms(Q);
  w_ = op_norms_ > 0 ? weight * norms_ / op_norms_ : 0.0;
  coupled_ = w_ > 0;
  P_ = P;
  Q_ = Q;
  system_.reset();
  iterations_ = 0;
  if (!coupled_) {
    plain_.lambda = lambda;
    C_ = plain_.forward(A, B, mu1, mu2);
    return C_;
  }
  A_ = A;
  B_ = B;
  const Eigen::MatrixXd R = B * A.transpose();  // k2 by k1
  if (solve == OrientedSolve::iterative || (solve == OrientedSolve::automatic && n > 1600)) {
    auto system = std::make_shared<System>(A, mu1, mu2, lambda, P, Q, w_);
    ridged_ = !system->factorize(0);
    if (!ridged_) iterations_ = system->solve(R, C_);
    if (ridged_ || iterations_ < 0) {
      ridged_ = true;
      if (!system->factorize(system->ridge_unit()) || (iterations_ = system->solve(R, C_)) < 0)
        throw NumericalError("OrientedFmap: the iterative solve did not converge even with a ridge");
    }
    system_ = std::move(system);
    return C_;
  }
  const Eigen::Index d = static_cast<Eigen::Index>(P.size());
  // Sums over the descriptors: P P^T, Q^T Q, and kron(P, Q) as one product,
  // cross(j + j' k1, i + i' k2) = sum_f P_f(j, j') Q_f(i, i').
  Eigen::MatrixXd PP = Eigen::MatrixXd::Zero(k1, k1), QQ = Eigen::MatrixXd::Zero(k2, k2);
  Eigen::MatrixXd VP(k1 * k1, d), VQ(k2 * k2, d);
  for (Eigen::Index f = 0; f < d; ++f) {
    const Eigen::MatrixXd& p = P[static_cast<size_t>(f)];
    const Eigen::MatrixXd& q = Q[static_cast<size_t>(f)];
    PP.noalias() += p * p.transpose();
    QQ.noalias() += q.transpose() * q;
    VP.col(f) = Eigen::Map<const Eigen::VectorXd>(p.data(), k1 * k1);
    VQ.col(f) = Eigen::Map<const Eigen::VectorXd>(q.data(), k2 * k2);
  }
  const Eigen::MatrixXd cross = VP * VQ.transpose();
  const Eigen::MatrixXd G = A * A.transpose();

  Eigen::MatrixXd H(n, n);
  for (Eigen::Index jp = 0; jp < k1; ++jp)
    for (Eigen::Index ip = 0; ip < k2; ++ip) {
      const Eigen::Index col = ip + jp * k2;
      for (Eigen::Index j = 0; j < k1; ++j)
        for (Eigen::Index i = 0; i < k2; ++i) {
          double h = -w_ * (cross(j + jp * k1, i + ip * k2) + cross(jp + j * k1, ip + i * k2));
          if (i == ip) h += G(j, jp) + w_ * PP(j, jp);
          if (j == jp) h += w_ * QQ(i, ip);
          H(i + j * k2, col) = h;
        }
    }
  for (Eigen::Index j = 0; j < k1; ++j)
    for (Eigen::Index i = 0; i < k2; ++i) H(i + j * k2, i + j * k2) += lambda * (mu1(j) - mu2(i)) * (mu1(j) - mu2(i));

  using Layer = RegularizedFmap<double>;
  llt_.compute(H);
  auto singular = [&] {
    if (llt_.info() != Eigen::Success) return true;
    const Eigen::VectorXd diag = llt_.matrixLLT().diagonal();
    return diag.minCoeff() * diag.minCoeff() <= diag.maxCoeff() * diag.maxCoeff() * Layer::kSingular;
  };
  ridged_ = singular();
  if (ridged_) {
    H.diagonal().array() += std::max(G.trace() / double(k1), 1.0) * Layer::kRidge;
    llt_.compute(H);
    if (llt_.info() != Eigen::Success) throw NumericalError("OrientedFmap: the system is singular even with a ridge");
  }
  const Eigen::VectorXd c = llt_.solve(Eigen::Map<const Eigen::VectorXd>(R.data(), n));
  C_ = Eigen::Map<const Eigen::MatrixXd>(c.data(), k2, k1);
  return C_;
}

void OrientedFmap::backward(const Eigen::MatrixXd& dC, Eigen::MatrixXd& dA, Eigen::MatrixXd& dB,
                            std::vector<Eigen::MatrixXd>& dP, std::vector<Eigen::MatrixXd>& dQ) const {
  if (!coupled_) {
    plain_.backward(dC, dA, dB);
    dP.assign(P_.size(), Eigen::MatrixXd());
    dQ.assign(Q_.size(), Eigen::MatrixXd());
    for (size_t f = 0; f < P_.size(); ++f) {
      dP[f] = Eigen::MatrixXd::Zero(P_[f].rows(), P_[f].cols());
      dQ[f] = Eigen::MatrixXd::Zero(Q_[f].rows(), Q_[f].cols());
    }
    return;
  }
  const Eigen::Index k1 = A_.rows(), k2 = B_.rows();
  if (dC.rows() != k2 || dC.cols() != k1) throw InputError("OrientedFmap::backward: dC has the wrong shape");
  if (dA.size() == 0) dA = Eigen::MatrixXd::Zero(A_.rows(), A_.cols());
  if (dB.size() == 0) dB = Eigen::MatrixXd::Zero(B_.rows(), B_.cols());
  Eigen::MatrixXd U(k2, k1);
  if (system_) {
    if (system_->solve(dC, U) < 0) throw NumericalError("OrientedFmap::backward: the iterative solve did not converge");
  } else {
    const Eigen::VectorXd u = llt_.solve(Eigen::Map<const Eigen::VectorXd>(dC.data(), dC.size()));
    U = Eigen::Map<const Eigen::MatrixXd>(u.data(), k2, k1);
  }
  dA += U.transpose() * B_ - (C_.transpose() * U + U.transpose() * C_) * A_;
  dB += U * A_;
  const size_t d = P_.size();
  dP.assign(d, Eigen::MatrixXd());
  dQ.assign(d, Eigen::MatrixXd());
  double dw = 0;  // dL/dw
  for (size_t f = 0; f < d; ++f) {
    const Eigen::MatrixXd R = C_ * P_[f] - Q_[f] * C_, S = U * P_[f] - Q_[f] * U;
    dP[f] = -w_ * (U.transpose() * R + C_.transpose() * S);
    dQ[f] = w_ * (R * U.transpose() + S * C_.transpose());
    dw -= (S.array() * R.array()).sum();
  }
  // w = weight * norms / op_norms: dw/dA = 2 w A / norms, dw/dP_f = -2 w P_f / op_norms.
  dA += (2 * w_ * dw / norms_) * A_;
  dB += (2 * w_ * dw / norms_) * B_;
  for (size_t f = 0; f < d; ++f) {
    dP[f] -= (2 * w_ * dw / op_norms_) * P_[f];
    dQ[f] -= (2 * w_ * dw / op_norms_) * Q_[f];
  }
}

Eigen::MatrixXd oriented_fmap(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::VectorXd& mu1,
                              const Eigen::VectorXd& mu2, double lambda, const std::vector<Eigen::MatrixXd>& P,
                              const std::vector<Eigen::MatrixXd>& Q, double weight, OrientedSolve solve) {
  OrientedFmap layer;
  layer.lambda = lambda;
  layer.weight = weight;
  layer.solve = solve;
  return layer.forward(A, B, mu1, mu2, P, Q);
}

}  // namespace gfm
