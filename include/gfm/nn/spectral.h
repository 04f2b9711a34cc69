// From point features to a functional map and the spectral loss (method.md), with adjoints.
//
//   A  = (M1 Phi1)_sub^T F1            (k1 by d)   projection of the source features
//   B  = (M2 Phi2)_sub^T F2            (k2 by d)   and of the target features
//   C  = RegularizedFmap(A, B, mu1, mu2)  (k2 by k1)  the paper's layer (lambda = 0: the old one)
//   l  = ||C - C_gt||_F^2                         the spectral loss
//
// F1, F2 are the network's features on the level-0 (subsampled) points of each shape, and
// (M Phi)_sub the rows of M Phi summed over each subsampling cell (subsample.h), so that
// A equals Phi^T M f for features constant on each cell.
#pragma once

#include <Eigen/Core>
#include <stdexcept>

#include "gfm/fmaps/fmap.h"
#include "gfm/nn/layers.h"
#include "gfm/nn/params.h"
#include "gfm/util/error.h"

namespace gfm::nn {

template <typename Scalar>
using ColMatrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;

// A = P^T F for the rows [begin, begin + P.rows()) of F (a shape inside a stacked batch).
// P: n by k projection rows (M Phi)_sub. Its backward dF[rows] += P dA is the adjoint.
//
// The features F are in Scalar (float in training); A is summed and returned in double
// whatever Scalar is, so that the k by k solve after it runs in double (the layer's ridge
// and its singular test are below float's rounding) and training's coefficients are the
// ones matching computes (GeomFmaps::coefficients). It costs n k d multiply-adds per shape,
// nothing next to the network.
template <typename Scalar>
struct SpectralProjection {
  const Eigen::MatrixXd* P = nullptr;  // the projection rows (not owned; they outlive the step)
  Eigen::Index begin = 0;

  void forward(Eigen::MatrixXd& A, const Matrix<Scalar>& F, Eigen::Index row_begin, const Eigen::MatrixXd& P_in) {
    if (row_begin < 0 || row_begin + P_in.rows() > F.rows())
      throw InputError("SpectralProjection: the shape's rows run past the feature matrix");
    P = &P_in;
    begin = row_begin;
    A.noalias() = P_in.transpose() * F.middleRows(row_begin, P_in.rows()).template cast<double>();
  }
  // P_in is kept by address for backward: a temporary would not live long enough.
  void forward(Eigen::MatrixXd& A, const Matrix<Scalar>& F, Eigen::Index row_begin,
               const Eigen::MatrixXd&& P_in) = delete;
  void backward(Matrix<Scalar>* dF, const Eigen::MatrixXd& dA) const {
    if (!dF) return;
    if (dF->size() == 0) throw InputError("SpectralProjection::backward: size dF to the stacked features first");
    GFM_ASSERT(P, "SpectralProjection::backward before forward");
    dF->middleRows(begin, P->rows()) += ((*P) * dA).template cast<Scalar>();
  }
};

// l = ||C - C_gt||_F^2; dC (if given) receives scale * dl/dC = scale * 2 (C - C_gt).
template <typename Scalar>
Scalar spectral_loss(const ColMatrix<Scalar>& C, const ColMatrix<Scalar>& C_gt, ColMatrix<Scalar>* dC = nullptr,
                     Scalar scale = Scalar(1)) {
  if (C.rows() != C_gt.rows() || C.cols() != C_gt.cols())
    throw InputError("spectral_loss: C and C_gt have different shapes");
  const ColMatrix<Scalar> diff = C - C_gt;
  if (dC) *dC = (Scalar(2) * scale) * diff;
  return diff.squaredNorm();
}

}  // namespace gfm::nn
