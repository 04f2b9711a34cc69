// KPConv's loops, compiled for the two scalar types the toolkit uses: float (training and
// matching) and double (gradient tests). include/gfm/nn/kpconv.h states the layer and its maths.
#include "gfm/nn/kpconv.h"

#include <cstddef>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "gfm/nn/parallel_gemm.h"
#include "gfm/util/error.h"

namespace gfm::nn {

namespace {

// Index of the lowest set bit of a non-zero mask.
inline int lowest_set_bit(std::uint32_t mask) {
#if defined(__GNUC__) || defined(__clang__)
  return __builtin_ctz(mask);
#else
  int b = 0;
  while (!(mask & 1u)) {
    mask >>= 1;
    ++b;
  }
  return b;
#endif
}

}  // namespace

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
            const int kb = lowest_set_bit(mask), k = 16 * b + kb;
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

template struct KPConv<float>;
template struct KPConv<double>;

}  // namespace gfm::nn
