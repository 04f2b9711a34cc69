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
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>
#ifdef _OPENMP
#include <omp.h>
#endif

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

// The members below are compiled for float and double once, in src/nn/kpconv.cpp; every other
// file links to that copy (explicit instantiation) instead of compiling its own.
template <typename Scalar>
void KPConv<Scalar>::forward(Matrix<Scalar>& out, const Eigen::MatrixXd& query_points,
                             const Eigen::MatrixXd& support_points, const NeighborMatrix& nbr,
                             const Matrix<Scalar>& features, const Scalar* params) {
  const Eigen::Index nq = query_points.rows(), ns = support_points.rows(), H = nbr.cols();
  const Eigen::Index cin = in_channels(), kc = W.rows;
  if (K < 1) throw InputError("KPConv: forward before declare");
  if (kernel.rows() != K || kernel.cols() != 3 || !(sigma > 0.0))
    throw InputError("KPConv: kernel not set (call set_kernel)");
  if (query_points.cols() != 3 || support_points.cols() != 3)
    throw InputError("KPConv: query and support points must be N by 3");
  if (nbr.rows() != nq) throw InputError("KPConv: neighbour list needs one row per query point");
  if (features.rows() != ns) throw InputError("KPConv: features need one row per support point");
  if (features.cols() != cin)
    throw InputError("KPConv: features have " + std::to_string(features.cols()) + " channels, the layer expects " +
                     std::to_string(cin));
  for (Eigen::Index t = 0; t < nbr.size(); ++t)
    if (nbr.data()[t] < 0 || nbr.data()[t] > ns)
      throw InputError("KPConv: neighbour index " + std::to_string(nbr.data()[t]) + " outside [0, " +
                       std::to_string(ns) + "] (Ns is the shadow index)");

  support_rows = ns;
  // Kernel coordinates by axis in blocks of 16, padded with far-away points (influence 0),
  // so that the squared distances of one neighbour to a block are one fixed-size vector
  // expression.
  using Block = Eigen::Array<Scalar, 16, 1>;
  using BlockVec = std::vector<Block, Eigen::aligned_allocator<Block>>;
  const int nblocks = (K + 15) / 16;
  BlockVec zx(static_cast<std::size_t>(nblocks), Block::Constant(Scalar(1e18))), zy = zx, zz = zx;
  for (int k = 0; k < K; ++k) {
    zx[static_cast<std::size_t>(k / 16)](k % 16) = static_cast<Scalar>(kernel(k, 0));
    zy[static_cast<std::size_t>(k / 16)](k % 16) = static_cast<Scalar>(kernel(k, 1));
    zz[static_cast<std::size_t>(k / 16)](k % 16) = static_cast<Scalar>(kernel(k, 2));
  }
  const Scalar sigma2 = static_cast<Scalar>(sigma * sigma), inv_sigma = static_cast<Scalar>(1.0 / sigma);

  G.resize(nq, kc);
  std::vector<std::vector<Influence>> parts;
#pragma omp parallel if (nq * H > 256)
  {
    int nt = 1, t = 0;
#ifdef _OPENMP
    nt = omp_get_num_threads();
    t = omp_get_thread_num();
#endif
#pragma omp single
    parts.resize(static_cast<std::size_t>(nt));
    // Contiguous blocks of queries in thread order: concatenating the parts keeps the
    // influences sorted by query whatever the number of threads.
    const Eigen::Index q0 = nq * t / nt, q1 = nq * (t + 1) / nt;
    std::vector<Influence> local;
    local.reserve(static_cast<std::size_t>((q1 - q0) * H * 2));
    std::vector<Influence> row(static_cast<std::size_t>(H * K));  // the influences of one query
    // Squared distances of one query's neighbours to the kernel points (slot s, block b
    // at s * nblocks + b) and bit masks of those below sigma^2, computed first without
    // data-dependent branches so that consecutive neighbours overlap.
    BlockVec dist2(static_cast<std::size_t>(H * nblocks));
    std::vector<std::uint32_t> masks(static_cast<std::size_t>(H * nblocks));
    for (Eigen::Index i = q0; i < q1; ++i) {
      const double xi0 = query_points(i, 0), xi1 = query_points(i, 1), xi2 = query_points(i, 2);
      for (Eigen::Index s = 0; s < H; ++s) {
        const int j = nbr(i, s);
        if (j == ns) continue;  // skipped again below
        const Scalar r0 = static_cast<Scalar>(support_points(j, 0) - xi0);
        const Scalar r1 = static_cast<Scalar>(support_points(j, 1) - xi1);
        const Scalar r2 = static_cast<Scalar>(support_points(j, 2) - xi2);
        for (int b = 0; b < nblocks; ++b) {
          const std::size_t bb = static_cast<std::size_t>(b), sb = static_cast<std::size_t>(s * nblocks + b);
          Block& d2 = dist2[sb];
          d2 = (zx[bb] - r0).square() + (zy[bb] - r1).square() + (zz[bb] - r2).square();
          std::uint32_t mask = 0;
          for (int kb = 0; kb < 16; ++kb) mask += d2(kb) < sigma2 ? (1u << kb) : 0u;
          masks[sb] = mask;
        }
      }
      Scalar* g = G.data() + i * kc;
      Eigen::Map<Vector<Scalar>>(g, kc).setZero();
      std::size_t n = 0;
      for (Eigen::Index s = 0; s < H; ++s) {
        const int j = nbr(i, s);
        if (j == ns) continue;
        const Eigen::Map<const Vector<Scalar>> f(features.data() + static_cast<Eigen::Index>(j) * cin, cin);
        for (int b = 0; b < nblocks; ++b) {
          const std::size_t sb = static_cast<std::size_t>(s * nblocks + b);
          for (std::uint32_t mask = masks[sb]; mask != 0; mask &= mask - 1) {
            const int kb = detail::lowest_set_bit(mask), k = 16 * b + kb;
            const Scalar hk = Scalar(1) - std::sqrt(dist2[sb](kb)) * inv_sigma;
            if (!(hk > Scalar(0))) continue;  // sqrt rounded up to sigma
            row[n++] = Influence{static_cast<int>(i), j, k, hk};
            Eigen::Map<Vector<Scalar>>(g + static_cast<Eigen::Index>(k) * cin, cin) += hk * f;
          }
        }
      }
      local.insert(local.end(), row.begin(), row.begin() + static_cast<std::ptrdiff_t>(n));
    }
    parts[static_cast<std::size_t>(t)] = std::move(local);
  }
  std::size_t total = 0;
  for (const auto& p : parts) total += p.size();
  influences.clear();
  influences.reserve(total);
  for (const auto& p : parts) influences.insert(influences.end(), p.begin(), p.end());

  out.resize(nq, W.cols);
  const auto w = view(params, W);
  detail::parallel_gemm(out, G, w, false);
}

template <typename Scalar>
void KPConv<Scalar>::backward(Matrix<Scalar>* d_features, const Matrix<Scalar>& d_out, const Scalar* params,
                              Scalar* grads) const {
  const Eigen::Index nq = G.rows(), kc = W.rows, cin = in_channels(), ns = support_rows;
  if (d_out.rows() != nq || d_out.cols() != W.cols)
    throw InputError("KPConv: output gradient has the wrong shape (or backward before forward)");
  if (grads) {
    auto dw = view(grads, W);
    detail::parallel_gemm(dw, G.transpose(), d_out, true);
  }
  if (!d_features) return;
  prepare_grad(*d_features, ns, cin, "KPConv");
  Matrix<Scalar> dG(nq, kc);
  const auto w = view(params, W);
  detail::parallel_gemm(dG, d_out, w.transpose(), false);

  // Influences grouped by support point (counting sort, stable: by query within a group).
  std::vector<std::size_t> start(static_cast<std::size_t>(ns) + 1, 0);
  for (const auto& e : influences) ++start[static_cast<std::size_t>(e.support) + 1];
  for (Eigen::Index j = 0; j < ns; ++j) start[j + 1] += start[j];
  std::vector<std::size_t> order(influences.size());
  {
    std::vector<std::size_t> cursor(start.begin(), start.end() - 1);
    for (std::size_t e = 0; e < influences.size(); ++e)
      order[cursor[static_cast<std::size_t>(influences[e].support)]++] = e;
  }
  Matrix<Scalar>& df = *d_features;
#pragma omp parallel for schedule(static) if (ns * cin > 4096)
  for (Eigen::Index j = 0; j < ns; ++j) {
    Eigen::Map<Vector<Scalar>> acc(df.data() + j * cin, cin);
    for (std::size_t t = start[j]; t < start[j + 1]; ++t) {
      const Influence& e = influences[order[t]];
      acc += e.h * Eigen::Map<const Vector<Scalar>>(
                       dG.data() + static_cast<Eigen::Index>(e.query) * kc + static_cast<Eigen::Index>(e.k) * cin, cin);
    }
  }
}

extern template struct KPConv<float>;
extern template struct KPConv<double>;

}  // namespace gfm::nn
