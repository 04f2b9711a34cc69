#include "gfm/fmaps/fmap.h"

#include <Eigen/Cholesky>

#include "gfm/util/error.h"

namespace gfm {

namespace {

double squared_norms(const std::vector<Eigen::MatrixXd>& ops) {
  double s = 0;
  for (const auto& op : ops) s += op.squaredNorm();
  return s;
}

}  // namespace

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
  if (!coupled_) {
    plain_.lambda = lambda;
    C_ = plain_.forward(A, B, mu1, mu2);
    return C_;
  }
  A_ = A;
  B_ = B;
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
  const Eigen::MatrixXd R = B * A.transpose();  // k2 by k1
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
  const Eigen::VectorXd u = llt_.solve(Eigen::Map<const Eigen::VectorXd>(dC.data(), dC.size()));
  const Eigen::Map<const Eigen::MatrixXd> U(u.data(), k2, k1);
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
                              const std::vector<Eigen::MatrixXd>& Q, double weight) {
  OrientedFmap layer;
  layer.lambda = lambda;
  layer.weight = weight;
  return layer.forward(A, B, mu1, mu2, P, Q);
}

}  // namespace gfm
