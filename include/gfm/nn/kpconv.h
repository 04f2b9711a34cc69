// Rigid kernel point convolution (KPConv, Thomas et al. 2019), method.md "Feature
// extractor (KPConv, rigid)", with its backward pass beside it. Conventions as in layers.h.
//
// For a query point x_i with neighbours y_j (support points) carrying features f_j:
//   h_ijk = max(0, 1 - ||(y_j - x_i) - z_k|| / sigma)         (influence of kernel point k)
//   out_i = sum_k (sum_j h_ijk f_j) W_k                        (W_k: cin by cout block k of W)
// Computed as one GEMM, out = G W, where G (Nq by K cin) gathers the influence-weighted
// neighbour features: G(i, k cin + c) = sum_j h_ijk f_j[c]. Positions and kernel points
// are constants (no gradient flows to them).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <string>
#include <vector>

#include "gfm/nn/layers.h"
#include "gfm/nn/params.h"
#include "gfm/pointcloud/neighbors.h"
#include "gfm/util/error.h"

namespace gfm::nn {

// Radius of the sphere holding the kernel points, in units of sigma (method.md: "kernel
// points inside radius 1.5 sigma_l").
constexpr double kKernelRadiusFactor = 1.5;

template <typename Scalar>
struct KPConv {
  ParamRef W;              // (K cin) by cout; rows k cin .. (k+1) cin - 1 are W_k
  int K = 0;               // number of kernel points
  Eigen::MatrixXd kernel;  // K by 3 kernel points z_k in absolute units, relative to the query
  double sigma = 0;        // influence extent (absolute units)

  // One non-zero influence: h = h_ijk for query i, support point j, kernel point k.
  struct Influence {
    int query;
    int support;
    int k;
    Scalar h;
  };
  // Cache for backward.
  Matrix<Scalar> G;                   // Nq by K cin gathered features (for dW)
  std::vector<Influence> influences;  // non-zero h_ijk, by query, then neighbour, then k (for d_features)
  Eigen::Index support_rows = 0;      // Ns

  // Adds W ((K cin) by cout, Kaiming uniform with fan_in = K cin) to layout as name + "/W".
  // The kernel is set separately (set_kernel). Throws InputError if K < 1.
  void declare(ParamLayout& layout, const std::string& name, int num_kernel_points, Eigen::Index cin,
               Eigen::Index cout) {
    if (num_kernel_points < 1) throw InputError("KPConv '" + name + "': needs at least one kernel point");
    if (cin < 1 || cout < 1) throw InputError("KPConv '" + name + "': channel counts must be >= 1");
    K = num_kernel_points;
    W = layout.add(name + "/W", static_cast<Eigen::Index>(K) * cin, cout, Init::KaimingUniform,
                   static_cast<Eigen::Index>(K) * cin);
  }
  Eigen::Index in_channels() const { return K > 0 ? W.rows / K : 0; }
  Eigen::Index out_channels() const { return W.cols; }

  // Sets the kernel from unit_points (K by 3, in the unit ball, e.g. kernel_points(K, seed))
  // and the extent sigma_in > 0: kernel = unit_points * 1.5 sigma_in, sigma = sigma_in.
  void set_kernel(const Eigen::MatrixXd& unit_points, double sigma_in) {
    if (unit_points.rows() != K || unit_points.cols() != 3)
      throw InputError("KPConv: kernel points must be K (" + std::to_string(K) + ") by 3");
    if (!(sigma_in > 0.0) || !std::isfinite(sigma_in)) throw InputError("KPConv: sigma must be > 0");
    if (!unit_points.allFinite()) throw InputError("KPConv: kernel points must be finite");
    kernel = unit_points * (kKernelRadiusFactor * sigma_in);
    sigma = sigma_in;
  }

  // out (Nq by cout) = KPConv of features (Ns by cin) living on support_points (Ns by 3)
  // at query_points (Nq by 3). nbr: Nq by H neighbour indices into the support points,
  // sorted by distance, padded with the shadow index Ns (shadow entries contribute
  // nothing; any column may hold them). Caches G and the non-zero influences for backward
  // (it does not keep pointers to the inputs). Throws InputError on shapes that
  // disagree, an index outside [0, Ns], or no kernel set.
  void forward(Matrix<Scalar>& out, const Eigen::MatrixXd& query_points, const Eigen::MatrixXd& support_points,
               const NeighborMatrix& nbr, const Matrix<Scalar>& features, const Scalar* params);

  // dW += G^T d_out (skipped when grads is null);
  // d_features (Ns by cin) += transposed gather of dG = d_out W^T:
  //   d_features_j += sum_{i,k} h_ijk dG(i, k cin .. (k+1) cin - 1)   (skipped when null).
  // The scatter runs over support points through an inverse influence list, so it is
  // race-free and its sums run in a fixed order. d_out: Nq by cout of the last forward.
  void backward(Matrix<Scalar>* d_features, const Matrix<Scalar>& d_out, const Scalar* params, Scalar* grads) const;
};

// The members above are compiled for float and double once, in src/nn/kpconv.cpp; every other
// file links to that copy.
extern template struct KPConv<float>;
extern template struct KPConv<double>;

}  // namespace gfm::nn
