#include "gfm/spatial/nearest_neighbors.h"
#include "gfm/util/error.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "util/finite.h"

#ifdef __AVX__
#include <immintrin.h>
#endif

namespace gfm {

namespace {

using Index = Eigen::Index;
using ConstRef = Eigen::Ref<const Eigen::MatrixXd>;
using RowMatrixXf = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Squared Euclidean distance between row j of `points` and row q of `queries`, summed in
// coordinate order in double: the reference value of a distance. Every candidate that the
// float scores cannot separate is decided by it.
double row_sq_dist(const ConstRef& points, Index j, const ConstRef& queries, Index q) {
  double s = 0;
  for (Index i = 0; i < points.cols(); ++i) {
    const double t = points(j, i) - queries(q, i);
    s += t * t;
  }
  return s;
}

// Plain double brute force (pathological inputs only: coordinates beyond float range).
void brute_force_nn(const ConstRef& points, const ConstRef& queries, Eigen::VectorXi& idx, Eigen::VectorXd& best) {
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
// plus a sum of d+1 products in any order). bound(x) is 2E(x), widened by 10%, plus a margin
// for the double rounding of the reference distances and of the centering. The same holds for
// any vector of norm at most R in place of p (a cluster centre, a mean of points) and any
// vector in place of x (another centre).
struct FloatScores {
  RowMatrixXf P;          // n by d+1: [p, |p|^2]
  RowMatrixXf Q;          // m by d+1: [-2x, 1]
  Eigen::VectorXd pn;     // |p|^2 (double)
  Eigen::VectorXd xnorm;  // |x|
  double R = 0, R2 = 0;
  Index d = 0;
  double bound_at(double x) const {
    constexpr double kUf = 0x1p-24, kUd = 0x1p-53;
    return 2.2 * (d + 4) * kUf * (R2 + 2 * R * x) + 8 * (d + 4) * kUd * (R + x) * (R + x);
  }
  double bound(Index q) const { return bound_at(xnorm(q)); }
  // Upper bound of the distance from x (norm xn) to a vector whose score against x is s.
  double upper(double s, double xn) const {
    return std::sqrt(std::max(0.0, s + xn * xn + bound_at(xn))) + 1e-9 * (R + xn);
  }
};

// Decides query q from its float scores s[0..len) against the points ids[0..len) (the
// identity when ids is null): certified float argmin, else double re-check of every point
// the bound cannot exclude (smallest distance, lowest index on ties).
struct Decider {
  const ConstRef& points;
  const ConstRef& queries;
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

// Number of clusters of the pruned search: about 5 sqrt(n), of sqrt(n) / 5 points each
// (ZoomOut's embeddings on FAUST_r: 4 to 6 sqrt(n) are equally fast).
Index cluster_count(Index n) {
  return std::clamp<Index>(static_cast<Index>(5 * std::sqrt(static_cast<double>(n))), 1, n);
}

// The clusters of one search: members, centres, radii, and the queries they are home to.
struct Clusters {
  Index K = 0;                        // clusters (none empty)
  std::vector<Index> start, order;    // cluster k holds the points order[start[k] .. start[k+1])
  std::vector<Index> qstart, qorder;  // and is the home of the queries qorder[qstart[k] .. qstart[k+1])
  RowMatrixXf Ps;                     // the float rows [p, |p|^2] in cluster order
  RowMatrixXf Cf, Cq;                 // centres c: [c, |c|^2] and [-2c, 1]
  Eigen::VectorXd radius;             // an upper bound of the radius of every cluster
  Eigen::VectorXd cbase;              // |c|^2 less the score bound: score(c', c) + cbase <= |c' - c|^2
  Index size(Index k) const { return start[k + 1] - start[k]; }
};

// Scratch space of one thread.
struct BlockWork {
  std::vector<char> use;
  std::vector<Index> kept, ids, cand;
  std::vector<double> ub;
  std::vector<int> near;
  RowMatrixXf Qg, Cg, Pg;
  Eigen::MatrixXf S;
};

// Decides the queries qorder[a .. a+nq) of home h; ch(c) is the score of centre c against c_h.
void decide_block(const Clusters& cl, const FloatScores& fs, const Decider& decide, Index h, const float* ch, Index a,
                  Index nq, BlockWork& w, Eigen::VectorXi& idx, Eigen::VectorXd& best) {
  const Index d = fs.d;
  w.Qg.resize(nq, d + 1);
  for (Index t = 0; t < nq; ++t) w.Qg.row(t) = fs.Q.row(cl.qorder[a + t]);
  // u_q from the points of the home cluster; T = max_q (u_q + |q - c_h|).
  w.S.noalias() = cl.Ps.middleRows(cl.start[h], cl.size(h)) * w.Qg.transpose();
  const Eigen::VectorXf sh = w.Qg * cl.Cf.row(h).transpose();
  w.ub.resize(nq);
  double T = 0;
  for (Index t = 0; t < nq; ++t) {
    const double x = fs.xnorm(cl.qorder[a + t]);
    w.ub[t] = fs.upper(w.S.col(t).minCoeff(), x);
    T = std::max(T, w.ub[t] + fs.upper(sh(t), x));
  }
  // The clusters with |c_h - c_k| - r_k <= T, then per query |x - c_k| - r_k <= u_q (squared,
  // the float scores less their error bounds).
  w.kept.clear();
  for (Index k = 0; k < cl.K; ++k) {
    const double lim = T + cl.radius(k);
    if (static_cast<double>(ch[k]) + cl.cbase(h) <= lim * lim) w.kept.push_back(k);
  }
  const Index nk = static_cast<Index>(w.kept.size());
  w.Cg.resize(nk, d + 1);
  for (Index i = 0; i < nk; ++i) w.Cg.row(i) = cl.Cf.row(w.kept[i]);
  w.S.noalias() = w.Cg * w.Qg.transpose();
  for (Index t = 0; t < nq; ++t) {
    const Index q = cl.qorder[a + t];
    const double x = fs.xnorm(q), base = x * x - fs.bound(q);
    for (Index i = 0; i < nk; ++i) {
      const double lim = w.ub[t] + cl.radius(w.kept[i]);
      w.use[w.kept[i]] |= static_cast<char>(static_cast<double>(w.S(i, t)) + base <= lim * lim);
    }
  }
  // The points of the clusters some query needs, scored and decided.
  Index np = 0;
  for (const Index k : w.kept)
    if (w.use[k]) np += cl.size(k);
  w.Pg.resize(np, d + 1);
  w.ids.resize(np);
  Index r = 0;
  for (const Index k : w.kept) {
    if (!w.use[k]) continue;
    w.use[k] = 0;
    w.Pg.middleRows(r, cl.size(k)) = cl.Ps.middleRows(cl.start[k], cl.size(k));
    std::copy(cl.order.begin() + cl.start[k], cl.order.begin() + cl.start[k + 1], w.ids.begin() + r);
    r += cl.size(k);
  }
  w.S.noalias() = w.Pg * w.Qg.transpose();
  for (Index t = 0; t < nq; ++t) {
    const Index q = cl.qorder[a + t];
    decide(w.S.col(t).data(), np, w.ids.data(), q, idx(q), best(q), w.cand);
  }
}

// The k-means step for the points of cluster h: each moves to its nearest centre (in float),
// looked for among the centres that can be within 2 |p - c_h| of c_h.
void move_to_nearest_centre(const Clusters& cl, Index h, const float* ch, BlockWork& w, std::vector<int>& next) {
  const Index d = cl.Cf.cols() - 1;
  w.near.clear();
  const double lim = 4 * cl.radius(h) * cl.radius(h) - cl.cbase(h);
  for (Index k = 0; k < cl.K; ++k)
    if (k != h && static_cast<double>(ch[k]) <= lim) w.near.push_back(static_cast<int>(k));
  for (Index t = cl.start[h]; t < cl.start[h + 1]; ++t) {
    const auto p = cl.Ps.row(t).head(d);
    float bv = (p - cl.Cf.row(h).head(d)).squaredNorm();
    int bk = static_cast<int>(h);
    const double plim = 4.0 * bv - cl.cbase(h);
    for (const int k : w.near) {
      if (static_cast<double>(ch[k]) > plim) continue;
      const float v = (p - cl.Cf.row(k).head(d)).squaredNorm();
      if (v < bv) {
        bv = v;
        bk = k;
      }
    }
    next[cl.order[t]] = bk;
  }
}

// The seeds of a search without a hint: K = cluster_count(n) points of a fixed pseudo-random
// sample (a partial Fisher-Yates shuffle), their ids and their float rows [s, |s|^2].
struct Seeds {
  std::vector<Index> ids;
  RowMatrixXf rows;
};

Seeds sample_seeds(const ConstRef& points, const Eigen::RowVectorXd& mu, Index d) {
  const Index n = points.rows();
  const Index K = cluster_count(n);
  std::vector<Index> all(n);
  for (Index j = 0; j < n; ++j) all[j] = j;
  std::uint64_t state = 0x9e3779b97f4a7c15ull;
  for (Index k = 0; k < K; ++k) {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    const Index r = k + static_cast<Index>((state >> 33) % static_cast<std::uint64_t>(n - k));
    std::swap(all[k], all[r]);
  }
  Seeds seeds;
  seeds.ids.assign(all.begin(), all.begin() + K);
  seeds.rows.resize(K, d + 1);
  for (Index k = 0; k < K; ++k) {
    const Eigen::RowVectorXd c = points.row(seeds.ids[k]) - mu;
    seeds.rows.row(k).head(d) = c.cast<float>();
    seeds.rows(k, d) = static_cast<float>(c.squaredNorm());
  }
  return seeds;
}

// The float rows [-2x, 1] of the queries q0 .. q0+nq-1, into fs.Q.
void write_query_rows(const ConstRef& queries, const Eigen::RowVectorXd& mu, FloatScores& fs, Index q0, Index nq) {
  const Index d = fs.d;
  for (Index i = 0; i < d; ++i)
    for (Index q = q0; q < q0 + nq; ++q) fs.Q(q, i) = static_cast<float>(-2.0 * (queries(q, i) - mu(i)));
  fs.Q.col(d).segment(q0, nq).setOnes();
}

// The float rows of the points j0 .. j0+nj-1 into fs.P, and the nearest seed of each (its
// cluster); G is scratch.
void cluster_by_nearest_seed(const ConstRef& points, const Eigen::RowVectorXd& mu, const Seeds& seeds, FloatScores& fs,
                             Index j0, Index nj, Eigen::MatrixXf& G, std::vector<int>& cluster) {
  const Index d = fs.d;
  for (Index i = 0; i < d; ++i)
    for (Index j = j0; j < j0 + nj; ++j) fs.P(j, i) = static_cast<float>(points(j, i) - mu(i));
  for (Index j = j0; j < j0 + nj; ++j) fs.P(j, d) = static_cast<float>(fs.pn(j));
  G.noalias() = seeds.rows.leftCols(d) * fs.P.block(j0, 0, nj, d).transpose();
  for (Index t = 0; t < nj; ++t) {
    Index k;
    (seeds.rows.col(d) - 2 * G.col(t)).minCoeff(&k);
    cluster[j0 + t] = static_cast<int>(k);
  }
}

// The float rows of the queries q0 .. q0+nq-1 into fs.Q, and the nearest seed point of each;
// G is scratch.
void find_nearest_seeds(const ConstRef& queries, const Eigen::RowVectorXd& mu, const Seeds& seeds, FloatScores& fs,
                        Index q0, Index nq, Eigen::MatrixXf& G, std::vector<int>& nearest_seed) {
  write_query_rows(queries, mu, fs, q0, nq);
  G.noalias() = seeds.rows * fs.Q.middleRows(q0, nq).transpose();
  for (Index t = 0; t < nq; ++t) {
    Index k;
    G.col(t).minCoeff(&k);
    nearest_seed[q0 + t] = static_cast<int>(seeds.ids[k]);
  }
}

// Clusters renumbered without the empty ones; the n points and the m queries (each in the
// cluster of near_point[q]) listed by cluster; cl's per-cluster arrays sized.
void sort_by_cluster(std::vector<int>& cluster, const int* near_point, Index n, Index m, Index d, Clusters& cl) {
  Index nids = 0;
  for (const int c : cluster) nids = std::max<Index>(nids, c + 1);
  std::vector<Index> count(nids, 0), renumber(nids, -1);
  for (const int c : cluster) ++count[c];
  for (Index c = 0; c < nids; ++c)
    if (count[c]) renumber[c] = cl.K++;
  for (int& c : cluster) c = static_cast<int>(renumber[c]);
  const Index K = cl.K;
  const auto sort_by = [K](Index len, const auto& key, std::vector<Index>& st, std::vector<Index>& ord) {
    st.assign(K + 1, 0);
    for (Index i = 0; i < len; ++i) ++st[key(i) + 1];
    for (Index k = 0; k < K; ++k) st[k + 1] += st[k];
    std::vector<Index> fill(st.begin(), st.end() - 1);
    ord.resize(len);
    for (Index i = 0; i < len; ++i) ord[fill[key(i)]++] = i;
  };
  sort_by(
      n, [&](Index j) { return cluster[j]; }, cl.start, cl.order);
  sort_by(
      m, [&](Index q) { return cluster[near_point[q]]; }, cl.qstart, cl.qorder);
  cl.Cf.resize(K, d + 1);
  cl.Cq.resize(K, d + 1);
  cl.cbase.resize(K);
  cl.radius.resize(K);
}

// Cluster k's float rows in cluster order (from the points with a hint, else copied from fs.P),
// its centre (the mean of the float rows, in double) and its radius (the float rows are within
// u |p| <= u R of the points, which the radius absorbs).
void place_cluster(const ConstRef& points, const Eigen::RowVectorXd& mu, const FloatScores& fs, bool hinted, Index k,
                   Clusters& cl) {
  const Index d = fs.d, t0 = cl.start[k], t1 = cl.start[k + 1];
  Eigen::RowVectorXd ctr = Eigen::RowVectorXd::Zero(d);
  for (Index t = t0; t < t1; ++t) {
    const Index j = cl.order[t];
    if (hinted) {
      cl.Ps.row(t).head(d) = (points.row(j) - mu).cast<float>();
      cl.Ps(t, d) = static_cast<float>(fs.pn(j));
    } else {
      cl.Ps.row(t) = fs.P.row(j);
    }
    ctr += cl.Ps.row(t).head(d).cast<double>();
  }
  ctr /= static_cast<double>(t1 - t0);
  double r2 = 0;
  for (Index t = t0; t < t1; ++t) r2 = std::max(r2, (cl.Ps.row(t).head(d).cast<double>() - ctr).squaredNorm());
  cl.radius(k) = std::sqrt(r2) * (1 + 1e-12) + 1.01 * 0x1p-24 * fs.R + 1e-9 * fs.R;
  cl.cbase(k) = ctr.squaredNorm() - fs.bound_at(ctr.norm());
  cl.Cf.row(k).head(d) = ctr.cast<float>();
  cl.Cf(k, d) = static_cast<float>(ctr.squaredNorm());
  cl.Cq.row(k).head(d) = (-2.0 * ctr).cast<float>();
  cl.Cq(k, d) = 1.0f;
}

// The home clusters h0 .. h0+ng-1: the scores of all centres against theirs (into CC), then for
// each the blocks of `block` queries it is home to, decided, and the k-means step of its points.
void search_home_clusters(const Clusters& cl, const FloatScores& fs, const Decider& decide, Index h0, Index ng,
                          Index block, Eigen::MatrixXf& CC, BlockWork& w, std::vector<int>& next_cluster,
                          Eigen::VectorXi& idx, Eigen::VectorXd& best) {
  CC.noalias() = cl.Cf * cl.Cq.middleRows(h0, ng).transpose();
  for (Index h = h0; h < h0 + ng; ++h) {
    const float* ch = CC.col(h - h0).data();
    for (Index a = cl.qstart[h]; a < cl.qstart[h + 1]; a += block)
      decide_block(cl, fs, decide, h, ch, a, std::min(block, cl.qstart[h + 1] - a), w, idx, best);
    move_to_nearest_centre(cl, h, ch, w, next_cluster);
  }
}
// Exact pruning by balls around clusters of the points.
//
// The clusters come from `cluster` (one id per point: the previous search's), or, without a
// hint, from a fixed pseudo-random sample of K seed points that every point joins by nearest
// seed. Each search computes the centres (means) and radii of those clusters in the current
// embedding, so the tests below hold whatever the clustering; then every point moves to its
// nearest centre for the next search (a k-means step).
//
// Every query has a home cluster: the cluster of `hint` (the previous answer), else of its
// nearest seed. For a block of queries with home h, the nearest point of h bounds every
// query's nearest distance from above (u_q); the nearest point of q can lie in cluster c only
// if |q - c_c| - r_c <= u_q. By the triangle inequality |c_h - c_c| <= |q - c_h| + |q - c_c|,
// so a cluster with |c_h - c_c| - r_c above max_q (u_q + |q - c_h|) is skipped for the whole
// block, the others are tested per query, and the union of the clusters the queries need is
// scored (float GEMM) and decided as in nn_all_pairs. The float error of every score used in
// a bound, and a relative margin, are folded into the tests, so no cluster holding the
// reference nearest point is dropped. Memory: O((n + m) d + K kGroup) beyond the inputs.
// One parallel region with one synchronization point inside (three without a hint): on a
// loaded machine every fork/join can cost a scheduler time slice.
void nn_clustered(const ConstRef& points, const Eigen::RowVectorXd& mu, FloatScores& fs, const Decider& decide,
                  const Eigen::VectorXi* hint, std::vector<int>& cluster, Eigen::VectorXi& idx, Eigen::VectorXd& best) {
  const ConstRef& queries = decide.queries;
  const Index n = points.rows(), m = queries.rows(), d = fs.d;
  constexpr Index kChunk = 256, kBlock = 64, kGroup = 16;
  const Index pchunks = (n + kChunk - 1) / kChunk, qchunks = (m + kChunk - 1) / kChunk;

  Seeds seeds;                    // without a hint: the seed points
  std::vector<int> nearest_seed;  // without a hint: the nearest seed point of every query
  if (!hint) {
    seeds = sample_seeds(points, mu, d);
    cluster.assign(n, 0);
    nearest_seed.resize(m);
  }
  const int* near_point = hint ? hint->data() : nearest_seed.data();  // a point near each query

  Clusters cl;
  cl.Ps.resize(n, d + 1);
  std::vector<int> next_cluster(n);
  if (hint) sort_by_cluster(cluster, near_point, n, m, d, cl);

#pragma omp parallel
  {
    if (!hint) {
      // 1. The nearest seed of every point and query (from their float rows).
      Eigen::MatrixXf G;
#pragma omp for schedule(dynamic)
      for (Index c = 0; c < pchunks + qchunks; ++c) {
        if (c < pchunks) {
          const Index j0 = c * kChunk;
          cluster_by_nearest_seed(points, mu, seeds, fs, j0, std::min(kChunk, n - j0), G, cluster);
        } else {
          const Index q0 = (c - pchunks) * kChunk;
          find_nearest_seeds(queries, mu, seeds, fs, q0, std::min(kChunk, m - q0), G, nearest_seed);
        }
      }
#pragma omp single
      sort_by_cluster(cluster, near_point, n, m, d, cl);
    }
    // 2. Float rows in cluster order, centres and radii; with a hint, also the float rows of
    // the queries.
#pragma omp for schedule(dynamic, 8)
    for (Index c = 0; c < cl.K + (hint ? qchunks : 0); ++c) {
      if (c >= cl.K) {
        const Index q0 = (c - cl.K) * kChunk;
        write_query_rows(queries, mu, fs, q0, std::min(kChunk, m - q0));
        continue;
      }
      place_cluster(points, mu, fs, hint != nullptr, c, cl);
    }
    // 3. kGroup clusters at a time: the scores of all centres against theirs, then for each
    // cluster the blocks of the queries it is home to and the k-means step of its points.
    BlockWork w;
    w.use.assign(cl.K, 0);
    Eigen::MatrixXf CC;
#pragma omp for schedule(dynamic) nowait
    for (Index g = 0; g < (cl.K + kGroup - 1) / kGroup; ++g) {
      const Index h0 = g * kGroup;
      search_home_clusters(cl, fs, decide, h0, std::min(kGroup, cl.K - h0), kBlock, CC, w, next_cluster, idx, best);
    }
  }
  cluster.swap(next_cluster);
}

}  // namespace

// Exact nearest neighbours: float scores (FloatScores) for speed, double decisions for
// exactness (Decider), and for large inputs exact ball pruning (nn_clustered).
Eigen::VectorXi NearestNeighborSearch::find(const Eigen::Ref<const Eigen::MatrixXd>& points,
                                            const Eigen::Ref<const Eigen::MatrixXd>& queries,
                                            Eigen::VectorXd* sq_dist) {
  if (points.cols() != queries.cols())
    throw InputError("nearest_neighbors: points have " + std::to_string(points.cols()) + " columns, queries " +
                     std::to_string(queries.cols()));
  if (points.rows() == 0) throw InputError("nearest_neighbors: no points");
  require_finite(points, "nearest neighbours: the points");
  require_finite(queries, "nearest neighbours: the queries");
  const Index n = points.rows(), m = queries.rows(), d = points.cols();
  Eigen::VectorXi idx = Eigen::VectorXi::Zero(m);
  Eigen::VectorXd best = Eigen::VectorXd::Zero(m);
  const auto finish = [&](bool clustered) {
    if (!clustered) cluster_.clear();
    last_ = idx;
    if (sq_dist) *sq_dist = best;
    return idx;
  };
  if (m == 0 || d == 0) return finish(false);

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
    return finish(false);
  }
  const Decider decide{points, queries, fs, sq_dist != nullptr};
  // Pruning pays once clusters have several points and, without a previous search to start
  // from, once the queries are many more than the seeds.
  const Index K = cluster_count(n);
  const bool hinted = last_.size() == m && static_cast<Index>(cluster_.size()) == n;
  fs.Q.resize(m, d + 1);
  if (n >= 8 * K && m >= (hinted ? K : 4 * K)) {
    if (!hinted) fs.P.resize(n, d + 1);  // with a hint, the float rows go straight into cluster order
    nn_clustered(points, mu, fs, decide, hinted ? &last_ : nullptr, cluster_, idx, best);
    return finish(true);
  }
  fs.P.resize(n, d + 1);
  fs.P.leftCols(d) = (points.rowwise() - mu).cast<float>();
  fs.P.col(d) = fs.pn.cast<float>();
  fs.Q.leftCols(d) = (-2.0 * (queries.rowwise() - mu)).cast<float>();
  fs.Q.col(d).setOnes();
  nn_all_pairs(fs, decide, idx, best);
  return finish(false);
}

void NearestNeighborSearch::reset() {
  cluster_.clear();
  last_.resize(0);
}

Eigen::VectorXi nearest_neighbors(const Eigen::MatrixXd& points, const Eigen::MatrixXd& queries,
                                  Eigen::VectorXd* sq_dist) {
  return NearestNeighborSearch().find(points, queries, sq_dist);
}

}  // namespace gfm
