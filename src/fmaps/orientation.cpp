#include "gfm/fmaps/orientation.h"
#include "gfm/util/error.h"

#include <algorithm>
#include <stdexcept>

namespace gfm {

OrientationOperators::OrientationOperators(const Mesh& mesh, const Eigen::MatrixXd& Phi,
                                           const Eigen::VectorXi& face_sign) {
  const int nf = mesh.num_faces(), k = static_cast<int>(Phi.cols());
  if (Phi.rows() != mesh.num_vertices()) throw InputError("OrientationOperators: the basis needs one row per vertex");
  if (face_sign.size() != nf) throw InputError("OrientationOperators: one sign per face is needed");
  faces_ = mesh.F;
  for (int t = 0; t < nf; ++t)
    if (face_sign(t) < 0) std::swap(faces_(t, 1), faces_(t, 2));
  corner_sums_.resize(nf, k);
  d1_.resize(nf, k);
  d2_.resize(nf, k);
  for (int t = 0; t < nf; ++t) {
    const auto p0 = Phi.row(faces_(t, 0)), p1 = Phi.row(faces_(t, 1)), p2 = Phi.row(faces_(t, 2));
    corner_sums_.row(t) = (p0 + p1 + p2) / 6.0;
    d1_.row(t) = p1 - p0;
    d2_.row(t) = p2 - p0;
  }
}

Eigen::MatrixXd OrientationOperators::of(const Eigen::VectorXd& f) const {
  const Eigen::Index nf = faces_.rows();
  Eigen::VectorXd u(nf), v(nf);  // f1 - f0 and f2 - f0 per face
  for (Eigen::Index t = 0; t < nf; ++t) {
    u(t) = f(faces_(t, 1)) - f(faces_(t, 0));
    v(t) = f(faces_(t, 2)) - f(faces_(t, 0));
  }
  // Row t of Y: det_T(f, phi_j) for every j.
  const Eigen::MatrixXd Y = u.asDiagonal() * d2_ - v.asDiagonal() * d1_;
  return corner_sums_.transpose() * Y;
}

std::vector<Eigen::MatrixXd> OrientationOperators::of_columns(const Eigen::MatrixXd& F) const {
  std::vector<Eigen::MatrixXd> out;
  out.reserve(static_cast<size_t>(F.cols()));
  for (Eigen::Index c = 0; c < F.cols(); ++c) out.push_back(of(F.col(c)));
  return out;
}

SpectralOrientation::SpectralOrientation(const Mesh& mesh, const Eigen::MatrixXd& Phi, const Eigen::VectorXi& face_sign)
    : k_(static_cast<int>(Phi.cols())) {
  const OrientationOperators ops(mesh, Phi, face_sign);
  stacked_.resize(Eigen::Index(k_) * k_, k_);
  for (int m = 0; m < k_; ++m) {
    const Eigen::MatrixXd X = ops.of(Phi.col(m));
    stacked_.col(m) = Eigen::Map<const Eigen::VectorXd>(X.data(), X.size());
  }
}

Eigen::MatrixXd SpectralOrientation::of(const Eigen::VectorXd& a) const {
  if (a.size() != k_) throw InputError("SpectralOrientation::of: need k coefficients");
  const Eigen::VectorXd x = stacked_ * a;
  return Eigen::Map<const Eigen::MatrixXd>(x.data(), k_, k_);
}

Eigen::VectorXd SpectralOrientation::backward(const Eigen::MatrixXd& dX) const {
  if (dX.rows() != k_ || dX.cols() != k_) throw InputError("SpectralOrientation::backward: need k by k");
  return stacked_.transpose() * Eigen::Map<const Eigen::VectorXd>(dX.data(), dX.size());
}

std::vector<int> orientation_columns(int d, int count) {
  const int m = std::max(0, std::min(count, d));
  std::vector<int> cols(static_cast<size_t>(m));
  for (int c = 0; c < m; ++c)
    cols[static_cast<size_t>(c)] =
        m == 1 ? 0 : static_cast<int>((static_cast<long long>(c) * (d - 1) + (m - 1) / 2) / (m - 1));
  return cols;
}

}  // namespace gfm
