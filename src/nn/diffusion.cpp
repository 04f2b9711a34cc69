// Learned diffusion's products, compiled for float (training and matching) and double
// (gradient tests). include/gfm/nn/diffusion.h states the layer and its derivatives.
#include "gfm/nn/diffusion.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "gfm/nn/layers.h"
#include "gfm/nn/parallel_gemm.h"
#include "gfm/util/error.h"
#include "nn/stacked_rows.h"

namespace gfm::nn {

namespace {

// E(j, c) = exp(-lambda_j t_c), computed in double and rounded once to Scalar.
template <typename Scalar>
Matrix<Scalar> decay(const Eigen::VectorXd& evals, const Eigen::VectorXd& times) {
  Matrix<Scalar> E(evals.size(), times.size());
  for (Eigen::Index j = 0; j < evals.size(); ++j)
    for (Eigen::Index c = 0; c < times.size(); ++c) E(j, c) = static_cast<Scalar>(std::exp(-evals(j) * times(c)));
  return E;
}

}  // namespace

template <typename Scalar>
DiffusionBasis<Scalar>::DiffusionBasis(const Eigen::MatrixXd& evecs, const Eigen::VectorXd& mass,
                                       const Eigen::VectorXd& eigenvalues, int k) {
  if (k < 1) throw InputError("DiffusionBasis: k must be at least 1");
  if (evecs.cols() < k || eigenvalues.size() < k)
    throw InputError("DiffusionBasis: the basis has " + std::to_string(evecs.cols()) + " functions and " +
                     std::to_string(eigenvalues.size()) + " eigenvalues, k is " + std::to_string(k));
  if (mass.size() != evecs.rows())
    throw InputError("DiffusionBasis: the mass has " + std::to_string(mass.size()) + " entries, the basis " +
                     std::to_string(evecs.rows()) + " rows");
  if (!(mass.array() > 0).all() || !mass.allFinite()) throw InputError("DiffusionBasis: the mass must be positive");
  evals = eigenvalues.head(k);
  if (!evals.allFinite()) throw InputError("DiffusionBasis: eigenvalues must be finite");
  // The first eigenvalue is 0 up to the solver's rounding, which may leave it slightly below;
  // such values are 0, a clearly negative one is an error.
  const double rounding = 1e-8 * std::max(1.0, evals.cwiseAbs().maxCoeff());
  if ((evals.array() < -rounding).any())
    throw InputError("DiffusionBasis: negative eigenvalue " + std::to_string(evals.minCoeff()));
  evals = evals.cwiseMax(0.0);
  Phi = evecs.leftCols(k).cast<Scalar>();
  PhiT_M = (evecs.leftCols(k).transpose() * mass.asDiagonal()).cast<Scalar>();
}

template <typename Scalar>
Eigen::VectorXd diffusion_times(const LearnedDiffusion<Scalar>& layer, const Scalar* params) {
  const auto theta = view(params, layer.theta);
  Eigen::VectorXd t(theta.cols());
  for (Eigen::Index c = 0; c < t.size(); ++c) t(c) = std::max(0.0, static_cast<double>(theta(0, c)));
  return t;
}

template <typename Scalar>
void LearnedDiffusion<Scalar>::forward(Matrix<Scalar>& y, const Matrix<Scalar>& x,
                                       const std::vector<ShapeRows<Scalar>>& shapes, const Scalar* params) {
  const Eigen::Index C = channels();
  if (x.cols() != C)
    throw InputError("LearnedDiffusion: features have " + std::to_string(x.cols()) + " channels, the layer " +
                     std::to_string(C));
  detail::check_rows_tile("LearnedDiffusion", shapes, x.rows(), [](const ShapeRows<Scalar>& s) { return s.basis; });
  shapes_ = shapes;
  rows_ = x.rows();
  spectra_.resize(shapes.size());
  const Eigen::VectorXd t = diffusion_times(*this, params);
  y.resize(x.rows(), C);
  for (size_t i = 0; i < shapes.size(); ++i) {
    const DiffusionBasis<Scalar>& b = *shapes[i].basis;
    Matrix<Scalar>& S = spectra_[i];
    S.resize(b.k(), C);
    detail::parallel_gemm(S, b.PhiT_M, x.middleRows(shapes[i].begin, b.rows()), false);
    const Matrix<Scalar> Z = (decay<Scalar>(b.evals, t).array() * S.array()).matrix();
    auto ys = y.middleRows(shapes[i].begin, b.rows());
    detail::parallel_gemm(ys, b.Phi, Z, false);
  }
}

template <typename Scalar>
void LearnedDiffusion<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy, const Scalar* params,
                                        Scalar* grads) const {
  const Eigen::Index C = channels();
  if (dy.rows() != rows_ || dy.cols() != C)
    throw InputError("LearnedDiffusion: output gradient has the wrong shape (or backward before forward)");
  if (dx) prepare_grad(*dx, rows_, C, "LearnedDiffusion");
  const Eigen::VectorXd t = diffusion_times(*this, params);
  Eigen::VectorXd dtheta = Eigen::VectorXd::Zero(C);
  for (size_t i = 0; i < shapes_.size(); ++i) {
    const DiffusionBasis<Scalar>& b = *shapes_[i].basis;
    const Matrix<Scalar> E = decay<Scalar>(b.evals, t);
    const Matrix<Scalar>& S = spectra_[i];
    Matrix<Scalar> dZ(b.k(), C);
    detail::parallel_gemm(dZ, b.Phi.transpose(), dy.middleRows(shapes_[i].begin, b.rows()), false);
    for (Eigen::Index j = 0; j < b.k(); ++j)
      for (Eigen::Index c = 0; c < C; ++c)
        dtheta(c) -=
            b.evals(j) * static_cast<double>(E(j, c)) * static_cast<double>(S(j, c)) * static_cast<double>(dZ(j, c));
    if (dx) {
      const Matrix<Scalar> dS = (E.array() * dZ.array()).matrix();
      auto dxs = dx->middleRows(shapes_[i].begin, b.rows());
      detail::parallel_gemm(dxs, b.PhiT_M.transpose(), dS, true);
    }
  }
  if (grads) {
    auto g = view(grads, theta);
    for (Eigen::Index c = 0; c < C; ++c) g(0, c) += static_cast<Scalar>(dtheta(c));
  }
}

template struct DiffusionBasis<float>;
template struct DiffusionBasis<double>;
template struct LearnedDiffusion<float>;
template struct LearnedDiffusion<double>;
template Eigen::VectorXd diffusion_times(const LearnedDiffusion<float>&, const float*);
template Eigen::VectorXd diffusion_times(const LearnedDiffusion<double>&, const double*);

}  // namespace gfm::nn
