// Benchmark of gfm::nearest_neighbors on real ZoomOut inputs (two FAUST_r shapes).
//
//   bench_nn [mesh_a.off mesh_b.off] [--cache DIR] [--reps N] [--no-legacy] [--no-flann]
//
// 1. match_shapes with default options (reports its own ZoomOut time);
// 2. ZoomOut (the default schedule) side by side: gfm::zoomout (one NearestNeighborSearch for
//    all iterations) and the same loop with the previous implementation (double GEMM blocks,
//    legacy_nn below); then the time of the searches inside the loop, with one
//    NearestNeighborSearch (as gfm::zoomout) and with a fresh nearest_neighbors call each time;
// 3. nearest_neighbors alone on the embeddings of the final map at d = 30, 60, 100:
//    current, legacy, FLANN exact kd-tree (if available), each checked against a plain
//    double brute force (indices must agree except on exact distance ties).
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#ifdef GFM_BENCH_FLANN
#include <flann/flann.hpp>
#endif

#include "gfm/fmaps/pointmap.h"
#include "gfm/fmaps/zoomout.h"
#include "gfm/match/pipeline.h"
#include "gfm/spatial/nearest_neighbors.h"
#include "gfm/spectral/shape.h"

namespace {

double cpu_now() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }  // all threads

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

// The implementation before this benchmark was written (kept verbatim for comparison).
Eigen::VectorXi legacy_nn(const Eigen::MatrixXd& points, const Eigen::MatrixXd& queries) {
  const Eigen::Index n = points.rows(), m = queries.rows();
  const Eigen::VectorXd pn = points.rowwise().squaredNorm();
  Eigen::VectorXi idx(m);
  constexpr Eigen::Index kBlock = 128;
  const Eigen::Index nblocks = (m + kBlock - 1) / kBlock;
#pragma omp parallel for schedule(dynamic)
  for (Eigen::Index b = 0; b < nblocks; ++b) {
    const Eigen::Index q0 = b * kBlock, nq = std::min(kBlock, m - q0);
    Eigen::MatrixXd S(n, nq);
    S.noalias() = points * queries.middleRows(q0, nq).transpose();
    for (Eigen::Index q = 0; q < nq; ++q) {
      const double* s = S.col(q).data();
      double bv = std::numeric_limits<double>::infinity();
      Eigen::Index bj = 0;
      for (Eigen::Index j = 0; j < n; ++j) {
        const double v = pn(j) - 2.0 * s[j];
        if (v < bv) {
          bv = v;
          bj = j;
        }
      }
      idx(q0 + q) = static_cast<int>(bj);
    }
  }
  return idx;
}

double row_sq_dist(const Eigen::MatrixXd& P, Eigen::Index j, const Eigen::MatrixXd& Q, Eigen::Index q) {
  double s = 0;
  for (Eigen::Index i = 0; i < P.cols(); ++i) {
    const double t = P(j, i) - Q(q, i);
    s += t * t;
  }
  return s;
}

// Plain double brute force: the reference.
Eigen::VectorXi reference_nn(const Eigen::MatrixXd& P, const Eigen::MatrixXd& Q, Eigen::VectorXd& dist) {
  Eigen::VectorXi idx(Q.rows());
  dist.resize(Q.rows());
  const Eigen::MatrixXd Pt = P.transpose(), Qt = Q.transpose();  // contiguous rows
#pragma omp parallel for schedule(dynamic, 32)
  for (Eigen::Index q = 0; q < Q.rows(); ++q) {
    double bv = std::numeric_limits<double>::infinity();
    Eigen::Index bj = 0;
    for (Eigen::Index j = 0; j < P.rows(); ++j) {
      double s = 0;
      for (Eigen::Index i = 0; i < P.cols(); ++i) {
        const double t = Pt(i, j) - Qt(i, q);
        s += t * t;
      }
      if (s < bv) {
        bv = s;
        bj = j;
      }
    }
    idx(q) = static_cast<int>(bj);
    dist(q) = bv;
  }
  return idx;
}

// Number of queries whose index differs from the reference without an exact tie.
int count_mismatches(const Eigen::VectorXi& got, const Eigen::VectorXi& ref, const Eigen::VectorXd& ref_dist,
                     const Eigen::MatrixXd& P, const Eigen::MatrixXd& Q, int* ties = nullptr) {
  int bad = 0, tie = 0;
  for (Eigen::Index q = 0; q < got.size(); ++q) {
    if (got(q) == ref(q)) continue;
    if (got(q) >= 0 && got(q) < P.rows() && row_sq_dist(P, got(q), Q, q) == ref_dist(q))
      ++tie;
    else
      ++bad;
  }
  if (ties) *ties = tie;
  return bad;
}

#ifdef GFM_BENCH_FLANN
Eigen::VectorXi flann_nn(const Eigen::MatrixXd& P, const Eigen::MatrixXd& Q, double* build_s) {
  using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  RowMat Pr = P, Qr = Q;
  const double t0 = now();
  flann::Matrix<double> data(Pr.data(), Pr.rows(), Pr.cols()), query(Qr.data(), Qr.rows(), Qr.cols());
  flann::Index<flann::L2<double>> index(data, flann::KDTreeSingleIndexParams(10));
  index.buildIndex();
  *build_s = now() - t0;
  std::vector<int> ind(Q.rows());
  std::vector<double> dst(Q.rows());
  flann::Matrix<int> mi(ind.data(), Q.rows(), 1);
  flann::Matrix<double> md(dst.data(), Q.rows(), 1);
  flann::SearchParams sp(flann::FLANN_CHECKS_UNLIMITED, 0);
  sp.cores = 0;  // all cores
  index.knnSearch(query, mi, md, 1, sp);
  return Eigen::Map<Eigen::VectorXi>(ind.data(), Q.rows());
}
#endif

// The ZoomOut loop of src/fmaps/zoomout.cpp with a pluggable nearest-neighbour search.
Eigen::VectorXi zoomout_with(const std::function<Eigen::VectorXi(const Eigen::MatrixXd&, const Eigen::MatrixXd&)>& nn,
                             const Eigen::MatrixXd& C0, const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b,
                             const Eigen::VectorXd& mass_b, int k0, int k1) {
  Eigen::MatrixXd C = C0.topLeftCorner(k0, k0);
  Eigen::VectorXi T;
  for (int k = k0; k < k1;) {
    T = nn(Phi_a.leftCols(C.cols()) * C.transpose(), Phi_b.leftCols(C.rows()));
    ++k;
    C = gfm::fmap_from_pointmap(T, Phi_a, Phi_b, mass_b, k, k);
  }
  return nn(Phi_a.leftCols(C.cols()) * C.transpose(), Phi_b.leftCols(C.rows()));
}

template <class F>
double median_time(int reps, F&& f) {
  std::vector<double> t;
  for (int r = 0; r < reps; ++r) {
    const double t0 = now();
    f();
    t.push_back(now() - t0);
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

struct Options {
  std::string fa = "/work/shared/data/FAUST_r/off/tr_reg_080.off", fb = "/work/shared/data/FAUST_r/off/tr_reg_081.off";
  std::string cache = "/tmp/gfm_bench_cache";
  int reps = 3;
  bool legacy = true, use_flann = true;
};

Options parse_options(int argc, char** argv) {
  Options o;
  std::vector<std::string> pos;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--cache" && i + 1 < argc)
      o.cache = argv[++i];
    else if (a == "--reps" && i + 1 < argc)
      o.reps = std::max(1, std::atoi(argv[++i]));
    else if (a == "--no-legacy")
      o.legacy = false;
    else if (a == "--no-flann")
      o.use_flann = false;
    else
      pos.push_back(a);
  }
  if (pos.size() == 2) o.fa = pos[0], o.fb = pos[1];
  return o;
}

// 2. ZoomOut side by side, gfm::zoomout and the loop with legacy_nn (best of runs); returns
// gfm::zoomout's map. Pipeline convention: a = target (s2), b = source (s1).
Eigen::VectorXi compare_zoomout(const gfm::Shape& s1, const gfm::Shape& s2, const gfm::MatchOptions& mo,
                                const gfm::MatchResult& mr, const Options& o) {
  const Eigen::MatrixXd &Phi_a = s2.basis.evecs, &Phi_b = s1.basis.evecs;
  const int k0 = mo.schedule.k0, k1 = mo.schedule.k1;
  Eigen::VectorXi T_new, T_old;
  double t_new = 0, t_old = 0, c_new = 1e30, c_old = 1e30;
  auto run_new = [&] {
    const double t0 = now(), c0 = cpu_now();
    T_new = gfm::zoomout(mr.C21_init, Phi_a, Phi_b, s1.mass, mo.schedule).T;
    t_new = std::min(t_new > 0 ? t_new : 1e30, now() - t0);
    c_new = std::min(c_new, cpu_now() - c0);
  };
  auto run_old = [&] {
    const double t0 = now(), c0 = cpu_now();
    T_old = zoomout_with(legacy_nn, mr.C21_init, Phi_a, Phi_b, s1.mass, k0, k1);
    t_old = std::min(t_old > 0 ? t_old : 1e30, now() - t0);
    c_old = std::min(c_old, cpu_now() - c0);
  };
  const int zreps = o.legacy ? 1 : o.reps;
  for (int r = 0; r < zreps; ++r) {
    run_new();
    if (o.legacy) run_old();
    run_new();
  }
  std::printf("zoomout %d->%d step 1 (best of runs): current %.3f s wall (%.3f s cpu)", k0, k1, t_new, c_new);
  if (o.legacy)
    std::printf(", legacy %.3f s wall (%.3f s cpu), speed-up %.1fx; final maps differ at %d of %d vertices", t_old,
                c_old, t_old / t_new, static_cast<int>((T_new.array() != T_old.array()).count()),
                static_cast<int>(T_new.size()));
  std::printf("\n");
  return T_new;
}

// Where the time of the current ZoomOut goes, with and without the state between searches
// (T_new: gfm::zoomout's map, which the loop must reproduce).
void zoomout_breakdown(const gfm::Shape& s1, const gfm::Shape& s2, const gfm::MatchOptions& mo,
                       const gfm::MatchResult& mr, const Eigen::VectorXi& T_new) {
  const Eigen::MatrixXd &Phi_a = s2.basis.evecs, &Phi_b = s1.basis.evecs;
  const int k0 = mo.schedule.k0, k1 = mo.schedule.k1;
  gfm::NearestNeighborSearch search;
  double t_search = 0, t_fresh = 0;
  auto timed_search = [&](const Eigen::MatrixXd& P, const Eigen::MatrixXd& Q) {
    const double t0 = now();
    Eigen::VectorXi r = search.find(P, Q);
    t_search += now() - t0;
    return r;
  };
  auto timed_fresh = [&](const Eigen::MatrixXd& P, const Eigen::MatrixXd& Q) {
    const double t0 = now();
    Eigen::VectorXi r = gfm::nearest_neighbors(P, Q);
    t_fresh += now() - t0;
    return r;
  };
  const double t0 = now();
  const Eigen::VectorXi T = zoomout_with(timed_search, mr.C21_init, Phi_a, Phi_b, s1.mass, k0, k1);
  const double t_all = now() - t0;
  const Eigen::VectorXi T_fresh = zoomout_with(timed_fresh, mr.C21_init, Phi_a, Phi_b, s1.mass, k0, k1);
  std::printf("zoomout breakdown (current): total %.3f s, NearestNeighborSearch %.3f s, rest %.3f s%s\n", t_all,
              t_search, t_all - t_search,
              (T.array() == T_new.array()).all() ? "" : " (map differs from gfm::zoomout!)");
  std::printf("  the same searches with a fresh nearest_neighbors call each: %.3f s%s\n", t_fresh,
              (T_fresh.array() == T.array()).all() ? "" : " (map differs!)");
}

// 3. nearest_neighbors alone on the points P and queries Q at one d: one table row; returns
// the current implementation's mismatches against the double brute force.
int time_nearest_neighbors(int d, const Eigen::MatrixXd& P, const Eigen::MatrixXd& Q, const Options& o) {
  Eigen::VectorXd ref_dist;
  const Eigen::VectorXi ref = reference_nn(P, Q, ref_dist);
  Eigen::VectorXi got, old, fl;
  double tc = 0, tl = 0, tf = -1, tfb = -1, cc = 1e30, cl = 1e30;
  for (int r = 0; r < 2; ++r) {  // interleave to share the machine's noise
    double c0 = cpu_now();
    const double a = median_time(o.reps, [&] { got = gfm::nearest_neighbors(P, Q); });
    cc = std::min(cc, (cpu_now() - c0) / o.reps);
    c0 = cpu_now();
    tc = r ? std::min(tc, a) : a;
    if (o.legacy) {
      const double b = median_time(o.reps, [&] { old = legacy_nn(P, Q); });
      tl = r ? std::min(tl, b) : b;
      cl = std::min(cl, (cpu_now() - c0) / o.reps);
    }
  }
#ifdef GFM_BENCH_FLANN
  if (o.use_flann) tf = median_time(1, [&] { fl = flann_nn(P, Q, &tfb); });
#endif
  if (!o.legacy) cl = 0;
  int ties = 0;
  const int bad = count_mismatches(got, ref, ref_dist, P, Q, &ties);
  std::printf("%5d %8d %8d %9.1fms %9.1fms %9.1fms %9.1fms %9.1fms %9.1fms  current %d/%d", d,
              static_cast<int>(P.rows()), static_cast<int>(Q.rows()), 1e3 * tc, 1e3 * tl, 1e3 * cc, 1e3 * cl, 1e3 * tf,
              1e3 * tfb, bad, ties);
  if (o.legacy) std::printf(", legacy %d", count_mismatches(old, ref, ref_dist, P, Q));
  if (fl.size()) std::printf(", flann %d", count_mismatches(fl, ref, ref_dist, P, Q));
  std::printf("\n");
  return bad;
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = parse_options(argc, argv);
  int threads = 1;
#ifdef _OPENMP
  threads = omp_get_max_threads();
#endif
  std::printf("threads: %d\n", threads);

  gfm::ShapeOptions so;
  so.cache_dir = o.cache;
  const gfm::Shape s1 = gfm::load_shape(o.fa, so), s2 = gfm::load_shape(o.fb, so);
  std::printf("shapes: %s (%d vertices), %s (%d vertices)\n", s1.name.c_str(), s1.num_vertices(), s2.name.c_str(),
              s2.num_vertices());

  const gfm::MatchOptions mo;
  const gfm::MatchResult mr = gfm::match_shapes(s1, s2, mo);
  std::printf("match_shapes (defaults, schedule %s): zoomout %.3f s (descriptors %.3f s, fmap %.3f s)\n",
              mo.schedule.to_string().c_str(), mr.seconds_zoomout, mr.seconds_descriptors, mr.seconds_fmap);

  const Eigen::VectorXi T_new = compare_zoomout(s1, s2, mo, mr, o);
  zoomout_breakdown(s1, s2, mo, mr, T_new);

  // nearest_neighbors alone on the final map's embeddings.
  std::printf("%5s %8s %8s %10s %10s %10s %10s %10s %10s  %s\n", "d", "n", "m", "current", "legacy", "cpu:cur",
              "cpu:leg", "flann", "flannbuild", "check (mismatches / exact ties vs double brute force)");
  const Eigen::MatrixXd &Phi_a = s2.basis.evecs, &Phi_b = s1.basis.evecs;
  int total_bad = 0;
  for (const int d : {30, 60, 100}) {
    if (d > mr.C21.rows()) continue;
    const Eigen::MatrixXd P = Phi_a.leftCols(d) * mr.C21.topLeftCorner(d, d).transpose();
    const Eigen::MatrixXd Q = Phi_b.leftCols(d);
    total_bad += time_nearest_neighbors(d, P, Q, o);
  }
  std::printf(total_bad ? "FAILED: current nearest_neighbors disagrees with the reference\n"
                        : "OK: current nearest_neighbors agrees with the double brute force\n");
  return total_bad ? 1 : 0;
}
