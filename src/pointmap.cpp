#include "gfm/pointmap.h"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#ifdef __AVX__
#include <immintrin.h>
#endif

namespace gfm {

namespace {

using Index = Eigen::Index;

// Squared Euclidean distance between row j of `points` and row q of `queries`, summed in
// coordinate order in double: the reference value of a distance. Every candidate that the
// float scores cannot separate is decided by it.
double row_sq_dist(const Eigen::MatrixXd& points, Index j, const Eigen::MatrixXd& queries, Index q) {
  double s = 0;
  for (Index i = 0; i < points.cols(); ++i) {
    const double t = points(j, i) - queries(q, i);
    s += t * t;
  }
  return s;
}

// Plain double brute force (pathological inputs only: coordinates beyond float range, NaN).
void brute_force_nn(const Eigen::MatrixXd& points, const Eigen::MatrixXd& queries, Eigen::VectorXi& idx,
                    Eigen::VectorXd& best) {
  const Index n = points.rows(), m = queries.rows();
#pragma omp parallel for schedule(dynamic, 16)
  for (Index q = 0; q < m; ++q) {
    double bv = std::numeric_limits<double>::infinity();
    Index bj = 0;
    for (Index j = 0; j < n; ++j) {
      const double v = row_sq_dist(points, j, queries, q);
      if (v < bv) {
        bv = v;
        bj = j;
      }
    }
    idx(q) = static_cast<int>(bj);
    best(q) = bv;
  }
}

inline void push_two(float v, float& l1, float& l2) {
  if (v < l2) {
    if (v < l1) {
      l2 = l1;
      l1 = v;
    } else {
      l2 = v;
    }
  }
}

// The two smallest values of s[0..n) (b2 == b1 when the minimum is repeated).
inline void two_smallest(const float* s, Index n, float& b1, float& b2) {
  float l1 = std::numeric_limits<float>::infinity(), l2 = l1;
  Index j = 0;
#ifdef __AVX__
  __m256 m1 = _mm256_set1_ps(l1), m2 = m1;
  for (; j + 8 <= n; j += 8) {
    const __m256 v = _mm256_loadu_ps(s + j);
    m2 = _mm256_min_ps(m2, _mm256_max_ps(m1, v));
    m1 = _mm256_min_ps(m1, v);
  }
  alignas(32) float a1[8], a2[8];
  _mm256_store_ps(a1, m1);
  _mm256_store_ps(a2, m2);
  for (int k = 0; k < 8; ++k) {
    push_two(a1[k], l1, l2);
    push_two(a2[k], l1, l2);
  }
#endif
  for (; j < n; ++j) push_two(s[j], l1, l2);
  b1 = l1;
  b2 = l2;
}

// First j with s[j] == v (v occurs in s).
inline Index find_first(const float* s, Index n, float v) {
  Index j = 0;
#ifdef __AVX__
  const __m256 t = _mm256_set1_ps(v);
  for (; j + 8 <= n; j += 8) {
    const int mask = _mm256_movemask_ps(_mm256_cmp_ps(_mm256_loadu_ps(s + j), t, _CMP_EQ_OQ));
    if (mask) return j + __builtin_ctz(static_cast<unsigned>(mask));
  }
#endif
  for (; j < n; ++j)
    if (s[j] == v) return j;
  return 0;
}

// Float scores of centered points against centered queries, and their error bounds.
//
// With mu the mean point, p = point - mu and x = query - mu, the float product
// [p, |p|^2] . [-2x, 1] is s ~ |p|^2 - 2 p.x, the squared distance minus |x|^2, within
// E(x) = (d+4) u (R^2 + 2 R |x|)  (u = 2^-24, R = max |p|: rounding of the inputs to float
// plus a sum of d+1 products in any order). `bound` is 2E(x), widened by 10%, plus a margin
// for the double rounding of the reference distances and of the centering.
struct FloatScores {
  Eigen::MatrixXf P;      // n by d+1: [p, |p|^2]
  Eigen::MatrixXf Q;      // m by d+1: [-2x, 1]
  Eigen::VectorXd pn;     // |p|^2 (double)
  Eigen::VectorXd xnorm;  // |x|
  double R = 0, R2 = 0;
  Index d = 0;
  double bound(Index q) const {
    constexpr double kUf = 0x1p-24, kUd = 0x1p-53;
    const double x = xnorm(q);
    return 2.2 * (d + 4) * kUf * (R2 + 2 * R * x) + 8 * (d + 4) * kUd * (R + x) * (R + x);
  }
};

// Decides query q from its float scores s[0..len) against the points ids[0..len) (the
// identity when ids is null): certified float argmin, else double re-check of every point
// the bound cannot exclude (smallest distance, lowest index on ties).
struct Decider {
  const Eigen::MatrixXd& points;
  const Eigen::MatrixXd& queries;
  const FloatScores& fs;
  bool want_dist;
  void operator()(const float* s, Index len, const Index* ids, Index q, int& out_idx, double& out_dist,
                  std::vector<Index>& cand) const {
    const double bound = fs.bound(q);
    float b1, b2;
    two_smallest(s, len, b1, b2);
    const double limit = static_cast<double>(b1) + bound;
    if (static_cast<double>(b2) > limit) {  // certified: a single candidate
      const Index k = find_first(s, len, b1);
      const Index j = ids ? ids[k] : k;
      out_idx = static_cast<int>(j);
      if (want_dist) out_dist = row_sq_dist(points, j, queries, q);
      return;
    }
    cand.clear();
    for (Index k = 0; k < len; ++k)
      if (static_cast<double>(s[k]) <= limit) cand.push_back(ids ? ids[k] : k);
    double bv = std::numeric_limits<double>::infinity();
    Index bj = cand.empty() ? 0 : cand.front();
    for (const Index j : cand) {
      const double v = row_sq_dist(points, j, queries, q);
      if (v < bv || (v == bv && j < bj)) {
        bv = v;
        bj = j;
      }
    }
    out_idx = static_cast<int>(bj);
    out_dist = bv;
  }
};

// Every query against every point, kBlock queries at a time.
void nn_all_pairs(const FloatScores& fs, const Decider& decide, Eigen::VectorXi& idx, Eigen::VectorXd& best) {
  const Index n = fs.P.rows(), m = fs.Q.rows();
  constexpr Index kBlock = 64;
  const Index nblocks = (m + kBlock - 1) / kBlock;
#pragma omp parallel
  {
    Eigen::MatrixXf S(n, kBlock);
    std::vector<Index> cand;
#pragma omp for schedule(dynamic)
    for (Index b = 0; b < nblocks; ++b) {
      const Index q0 = b * kBlock, nq = std::min(kBlock, m - q0);
      S.leftCols(nq).noalias() = fs.P * fs.Q.middleRows(q0, nq).transpose();
      for (Index k = 0; k < nq; ++k) decide(S.col(k).data(), n, nullptr, q0 + k, idx(q0 + k), best(q0 + k), cand);
    }
  }
}

// Exact pruning by balls. K centers drawn from the points; every point joins its (roughly)
// nearest center, giving clusters with a radius r_c measured in double. A center is a point,
// and so is every point of the query's home cluster (nearest center), so the best of them
// bounds the nearest-neighbour distance from above (u_q), and cluster c can hold the nearest
// point of q only if |q - center_c| - r_c <= u_q. Queries are grouped by home cluster; each
// group is scored (float GEMM) against the union of the clusters its queries need and decided
// as in nn_all_pairs. The float error of every score used in a bound, and a relative margin,
// are folded into the tests, so no cluster holding the reference nearest point is dropped.
// One parallel region with three synchronization points: on a loaded machine every
// fork/join can cost a scheduler time slice.
void nn_pruned(const Eigen::MatrixXd& points, const Eigen::MatrixXd& queries, const Eigen::RowVectorXd& mu,
               FloatScores& fs, const Decider& decide, Index K, Eigen::VectorXi& idx, Eigen::VectorXd& best) {
  const Index n = points.rows(), m = queries.rows(), d = fs.d;
  fs.P.resize(n, d + 1);
  fs.Q.resize(m, d + 1);
  // Centers: a fixed pseudo-random sample (deterministic), in increasing order.
  std::vector<Index> centers(K);
  {
    std::vector<Index> all(n);
    for (Index j = 0; j < n; ++j) all[j] = j;
    std::uint64_t state = 0x9e3779b97f4a7c15ull;
    for (Index k = 0; k < K; ++k) {
      state = state * 6364136223846793005ull + 1442695040888963407ull;
      const Index r = k + static_cast<Index>((state >> 33) % static_cast<std::uint64_t>(n - k));
      std::swap(all[k], all[r]);
    }
    std::copy(all.begin(), all.begin() + K, centers.begin());
    std::sort(centers.begin(), centers.end());
  }
  Eigen::MatrixXf Cp(K, d + 1);  // [c, |c|^2] for the centers, as in fs.P
  for (Index k = 0; k < K; ++k) {
    const Eigen::RowVectorXd c = points.row(centers[k]) - mu;
    Cp.row(k).head(d) = c.cast<float>();
    Cp(k, d) = static_cast<float>(c.squaredNorm());
  }
  const Eigen::MatrixXf Cm2 = -2.0f * Cp.leftCols(d);
  const Eigen::VectorXf cn = Cp.col(d);

  constexpr Index kChunk = 256, kBlock = 64;
  const Index pchunks = (n + kChunk - 1) / kChunk, qchunks = (m + kChunk - 1) / kChunk;
  std::vector<int> owner(n), home(m);
  std::vector<double> upper(m), radius(K, 0.0);
  Eigen::MatrixXf D(K, m);  // query-to-center scores (squared distance minus |x|^2)
  std::vector<Index> start(K + 1, 0), order(n), qstart(K + 1, 0), qorder(m);
  Eigen::MatrixXf Ps(n, d + 1);  // fs.P in cluster order
  std::vector<std::pair<Index, Index>> work;  // ranges of qorder

#pragma omp parallel
  {
    Eigen::MatrixXf G(K, kChunk);
#pragma omp for schedule(dynamic)
    for (Index c = 0; c < pchunks + qchunks; ++c) {
      if (c < pchunks) {  // float rows of points, and their (approximate) nearest center
        const Index j0 = c * kChunk, nj = std::min(kChunk, n - j0);
        for (Index i = 0; i < d; ++i)
          for (Index j = j0; j < j0 + nj; ++j) fs.P(j, i) = static_cast<float>(points(j, i) - mu(i));
        for (Index j = j0; j < j0 + nj; ++j) fs.P(j, d) = static_cast<float>(fs.pn(j));
        G.leftCols(nj).noalias() = Cm2 * fs.P.block(j0, 0, nj, d).transpose();
        for (Index t = 0; t < nj; ++t) {
          Eigen::Index k;
          (G.col(t) + cn).minCoeff(&k);
          owner[j0 + t] = static_cast<int>(k);
        }
      } else {  // float rows of queries, their scores against the centers, home and u_q
        const Index q0 = (c - pchunks) * kChunk, nq = std::min(kChunk, m - q0);
        for (Index i = 0; i < d; ++i)
          for (Index q = q0; q < q0 + nq; ++q) fs.Q(q, i) = static_cast<float>(-2.0 * (queries(q, i) - mu(i)));
        fs.Q.col(d).segment(q0, nq).setOnes();
        D.middleCols(q0, nq).noalias() = Cp * fs.Q.middleRows(q0, nq).transpose();
        for (Index q = q0; q < q0 + nq; ++q) {
          Eigen::Index k;
          const double dmin = D.col(q).minCoeff(&k);
          home[q] = static_cast<int>(k);
          const double x = fs.xnorm(q);
          upper[q] = std::sqrt(std::max(0.0, dmin + x * x + fs.bound(q))) + 1e-9 * (fs.R + x);
        }
      }
    }
#pragma omp single
    {
      for (Index k = 0; k < K; ++k) owner[centers[k]] = static_cast<int>(k);
      for (Index j = 0; j < n; ++j) ++start[owner[j] + 1];
      for (Index k = 0; k < K; ++k) start[k + 1] += start[k];
      std::vector<Index> fill(start.begin(), start.end() - 1);
      for (Index j = 0; j < n; ++j) order[fill[owner[j]]++] = j;
      for (Index t = 0; t < n; ++t) Ps.row(t) = fs.P.row(order[t]);
      for (Index k = 0; k < K; ++k) {
        double r2 = 0;
        for (Index t = start[k]; t < start[k + 1]; ++t)
          r2 = std::max(r2, row_sq_dist(points, order[t], points, centers[k]));
        radius[k] = std::sqrt(r2);
      }
      for (Index q = 0; q < m; ++q) ++qstart[home[q] + 1];
      for (Index k = 0; k < K; ++k) qstart[k + 1] += qstart[k];
      fill.assign(qstart.begin(), qstart.end() - 1);
      for (Index q = 0; q < m; ++q) qorder[fill[home[q]]++] = q;
      for (Index k = 0; k < K; ++k)
        for (Index a = qstart[k]; a < qstart[k + 1]; a += kBlock)
          work.emplace_back(a, std::min(qstart[k + 1], a + kBlock));
    }

    std::vector<char> keep(K);
    std::vector<Index> ids, cand;
    std::vector<double> ub(kBlock);
    Eigen::MatrixXf Pg, Qg, S;
#pragma omp for schedule(dynamic)
    for (std::size_t w = 0; w < work.size(); ++w) {
      const Index a = work[w].first, nq = work[w].second - a;
      Qg.resize(nq, d + 1);
      for (Index t = 0; t < nq; ++t) Qg.row(t) = fs.Q.row(qorder[a + t]);
      {  // tighter upper bounds: the nearest point of the home cluster
        const Index h = home[qorder[a]], len = start[h + 1] - start[h];
        S.resize(len, nq);
        S.noalias() = Ps.middleRows(start[h], len) * Qg.transpose();
        for (Index t = 0; t < nq; ++t) {
          const Index q = qorder[a + t];
          const double x = fs.xnorm(q);
          const double u = std::sqrt(std::max(0.0, static_cast<double>(S.col(t).minCoeff()) + x * x + fs.bound(q))) +
                           1e-9 * (fs.R + x);
          ub[t] = std::min(upper[q], u);
        }
      }
      std::fill(keep.begin(), keep.end(), 0);
      for (Index t = 0; t < nq; ++t) {
        const Index q = qorder[a + t];
        // |x - center_k| - r_k <= u, squared; the float score less its error bound gives a
        // lower bound of |x - center_k|^2.
        const float* dk = D.col(q).data();
        const double x = fs.xnorm(q), base = x * x - fs.bound(q), u = ub[t];
        for (Index k = 0; k < K; ++k) {
          const double lim = u + radius[k];
          keep[k] |= static_cast<char>(static_cast<double>(dk[k]) + base <= lim * lim);
        }
      }
      Index np = 0;
      for (Index k = 0; k < K; ++k)
        if (keep[k]) np += start[k + 1] - start[k];
      Pg.resize(np, d + 1);
      ids.resize(np);
      Index r = 0;
      for (Index k = 0; k < K; ++k) {
        if (!keep[k]) continue;
        const Index len = start[k + 1] - start[k];
        Pg.middleRows(r, len) = Ps.middleRows(start[k], len);
        std::copy(order.begin() + start[k], order.begin() + start[k + 1], ids.begin() + r);
        r += len;
      }
      S.resize(np, nq);
      S.noalias() = Pg * Qg.transpose();
      for (Index t = 0; t < nq; ++t) {
        const Index q = qorder[a + t];
        decide(S.col(t).data(), np, ids.data(), q, idx(q), best(q), cand);
      }
    }
  }
}

}  // namespace

// Exact nearest neighbours: float scores (FloatScores) for speed, double decisions for
// exactness (Decider), and for large inputs exact ball pruning (nn_pruned).
Eigen::VectorXi nearest_neighbors(const Eigen::MatrixXd& points, const Eigen::MatrixXd& queries,
                                  Eigen::VectorXd* sq_dist) {
  if (points.cols() != queries.cols())
    throw std::invalid_argument("nearest_neighbors: points have " + std::to_string(points.cols()) +
                                " columns, queries " + std::to_string(queries.cols()));
  if (points.rows() == 0) throw std::invalid_argument("nearest_neighbors: no points");
  const Index n = points.rows(), m = queries.rows(), d = points.cols();
  Eigen::VectorXi idx = Eigen::VectorXi::Zero(m);
  Eigen::VectorXd best = Eigen::VectorXd::Zero(m);
  if (m == 0 || d == 0) {
    if (sq_dist) *sq_dist = best;
    return idx;
  }

  FloatScores fs;
  fs.d = d;
  const Eigen::RowVectorXd mu = points.colwise().mean();
  fs.pn = (points.rowwise() - mu).rowwise().squaredNorm();
  fs.xnorm = (queries.rowwise() - mu).rowwise().norm();
  fs.R2 = fs.pn.maxCoeff();
  fs.R = std::sqrt(fs.R2);
  const double X = fs.xnorm.maxCoeff();
  // Float scores are useless beyond float range or when d u is not small: plain double.
  if (!(std::isfinite(fs.R2) && std::isfinite(X) && fs.R2 + 2 * fs.R * X < 1e36 && (d + 4) * 0x1p-24 < 1e-3)) {
    brute_force_nn(points, queries, idx, best);
    if (sq_dist) *sq_dist = best;
    return idx;
  }
  const Decider decide{points, queries, fs, sq_dist != nullptr};
  // Pruning pays once the K centers cost little next to all pairs (K = 4 sqrt(n): about 280
  // for n = 5000, where ZoomOut's embeddings then score 3-15% of the pairs).
  const Index K = static_cast<Index>(std::sqrt(static_cast<double>(n)) * 4);
  if (n >= 8 * K && m >= 4 * K) {
    nn_pruned(points, queries, mu, fs, decide, K, idx, best);
  } else {
    fs.P.resize(n, d + 1);
    fs.P.leftCols(d) = (points.rowwise() - mu).cast<float>();
    fs.P.col(d) = fs.pn.cast<float>();
    fs.Q.resize(m, d + 1);
    fs.Q.leftCols(d) = (-2.0 * (queries.rowwise() - mu)).cast<float>();
    fs.Q.col(d).setOnes();
    nn_all_pairs(fs, decide, idx, best);
  }
  if (sq_dist) *sq_dist = best;
  return idx;
}

Eigen::VectorXi pointmap_from_fmap(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Phi_a,
                                   const Eigen::MatrixXd& Phi_b) {
  const Eigen::Index kb = C_ab.rows(), ka = C_ab.cols();
  if (Phi_a.cols() < ka || Phi_b.cols() < kb)
    throw std::invalid_argument("pointmap_from_fmap: the bases have fewer columns than the functional map");
  const Eigen::MatrixXd emb_a = Phi_a.leftCols(ka) * C_ab.transpose();  // #V_a by kb
  return nearest_neighbors(emb_a, Phi_b.leftCols(kb));
}

Eigen::MatrixXd fmap_from_pointmap(const Eigen::VectorXi& T_ba, const Eigen::MatrixXd& Phi_a,
                                   const Eigen::MatrixXd& Phi_b, const Eigen::VectorXd& mass_b, int ka, int kb) {
  if (T_ba.size() != Phi_b.rows() || mass_b.size() != Phi_b.rows())
    throw std::invalid_argument("fmap_from_pointmap: the point map needs one entry per vertex of b");
  if (Phi_a.cols() < ka || Phi_b.cols() < kb) throw std::invalid_argument("fmap_from_pointmap: k exceeds the basis size");
  Eigen::MatrixXd pulled(Phi_b.rows(), ka);  // Pi_ba Phi_a[:, :ka]
  for (Eigen::Index y = 0; y < Phi_b.rows(); ++y) {
    const int x = T_ba(y);
    if (x < 0 || x >= Phi_a.rows()) throw std::invalid_argument("fmap_from_pointmap: point map index out of range");
    pulled.row(y) = Phi_a.row(x).head(ka);
  }
  // Materialize M_b Phi_b first: a diagonal factor inside a matrix product is otherwise
  // re-evaluated while packing, which is several times slower than the product itself.
  const Eigen::MatrixXd MPhi_b = mass_b.asDiagonal() * Phi_b.leftCols(kb);
  return MPhi_b.transpose() * pulled;
}

Eigen::MatrixXd fmap_from_correspondences(const Eigen::VectorXi& idx_a, const Eigen::VectorXi& idx_b,
                                          const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b, int ka, int kb) {
  if (idx_a.size() != idx_b.size() || idx_a.size() == 0)
    throw std::invalid_argument("fmap_from_correspondences: index lists must be non-empty and of equal length");
  const Eigen::Index L = idx_a.size();
  Eigen::MatrixXd Pa(L, ka), Pb(L, kb);
  for (Eigen::Index l = 0; l < L; ++l) {
    if (idx_a(l) < 0 || idx_a(l) >= Phi_a.rows() || idx_b(l) < 0 || idx_b(l) >= Phi_b.rows())
      throw std::invalid_argument("fmap_from_correspondences: index out of range");
    Pa.row(l) = Phi_a.row(idx_a(l)).head(ka);
    Pb.row(l) = Phi_b.row(idx_b(l)).head(kb);
  }
  // Pb C = Pa in the least-squares sense (the pull-back relation Pi_ba Phi_a = Phi_b C_ab
  // restricted to the corresponding rows): C = Pb^+ Pa, kb by ka.
  return Pb.colPivHouseholderQr().solve(Pa);
}

}  // namespace gfm
