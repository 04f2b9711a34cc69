#include "gfm/fmaps/zoomout.h"

#include <omp.h>

#include <sstream>
#include <stdexcept>
#include <vector>

#include "gfm/fmaps/pointmap.h"
#include "gfm/spatial/farthest_point.h"
#include "gfm/spatial/nearest_neighbors.h"
#include "gfm/util/error.h"

namespace gfm {

std::string ZoomOutSchedule::to_string() const {
  return std::to_string(k0) + ":" + std::to_string(k1) + ":" + std::to_string(step);
}

ZoomOutSchedule parse_zoomout_schedule(const std::string& text) {
  ZoomOutSchedule s;
  std::istringstream in(text);
  std::string part;
  int vals[3] = {0, 0, 1}, count = 0;
  while (std::getline(in, part, ':')) {
    if (count == 3) throw InputError("ZoomOut schedule '" + text + "': expected k0:k1[:step]");
    try {
      size_t used = 0;
      vals[count] = std::stoi(part, &used);
      if (used != part.size()) throw InputError(part);
    } catch (const std::exception&) {
      throw InputError("ZoomOut schedule '" + text + "': '" + part + "' is not an integer");
    }
    ++count;
  }
  if (count < 2) throw InputError("ZoomOut schedule '" + text + "': expected k0:k1[:step]");
  s.k0 = vals[0];
  s.k1 = vals[1];
  s.step = vals[2];
  if (s.k0 < 1 || s.k1 < s.k0 || s.step < 1)
    throw InputError("ZoomOut schedule '" + text + "': need 1 <= k0 <= k1 and step >= 1");
  return s;
}

namespace {

// out = A * B with the rows of A split over the threads (A tall and thin, B small).
void parallel_rows_product(const Eigen::Ref<const Eigen::MatrixXd>& A, const Eigen::MatrixXd& B, Eigen::MatrixXd& out) {
  out.resize(A.rows(), B.cols());
#pragma omp parallel
  {
    const Eigen::Index nt = omp_get_num_threads(), t = omp_get_thread_num();
    const Eigen::Index r0 = A.rows() * t / nt, r1 = A.rows() * (t + 1) / nt;
    out.middleRows(r0, r1 - r0).noalias() = A.middleRows(r0, r1 - r0) * B;
  }
}

// C_ab (k by k) = (M_b Phi_b)[:, :k]^T Phi_a[T_ba, :k], with MPhi_bT = (M_b Phi_b)^T
// precomputed (k1 by #V_b) and the sum over the vertices of b split over the threads.
Eigen::MatrixXd fmap_from_pointmap_k(const Eigen::VectorXi& T_ba, const Eigen::MatrixXd& Phi_a,
                                     const Eigen::MatrixXd& MPhi_bT, int k) {
  const Eigen::Index nb = MPhi_bT.cols();
  std::vector<Eigen::MatrixXd> partial(static_cast<size_t>(omp_get_max_threads()));
#pragma omp parallel
  {
    const Eigen::Index nt = omp_get_num_threads(), t = omp_get_thread_num();
    const Eigen::Index y0 = nb * t / nt, y1 = nb * (t + 1) / nt;
    Eigen::MatrixXd G(y1 - y0, k);  // Pi_ba Phi_a[:, :k], rows y0..y1
    for (Eigen::Index y = y0; y < y1; ++y) G.row(y - y0) = Phi_a.row(T_ba(y)).head(k);
    partial[static_cast<size_t>(t)].noalias() = MPhi_bT.block(0, y0, k, y1 - y0) * G;
  }
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(k, k);
  for (const auto& p : partial)
    if (p.size() != 0) C += p;
  return C;
}

// The iterations on the rows Phi_a_it (of a) and Phi_b_it (of b) with the weights w_b of
// the rows of b, then the point map of the final C_ab for every vertex of b. Exact: the
// full matrices and w_b = mass_b; sampled: the sampled rows and the cell masses.
ZoomOutResult run_zoomout(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Phi_a_it, const Eigen::MatrixXd& Phi_b_it,
                          const Eigen::VectorXd& w_b, const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b,
                          const ZoomOutSchedule& schedule, const std::function<void(int, int)>& progress) {
  const int k0 = schedule.k0, k1 = schedule.k1;
  // The same steps as pointmap_from_fmap / fmap_from_pointmap, with the loop-invariant
  // (W_b Phi_b)^T computed once and the products split over the threads.
  const Eigen::MatrixXd MPhi_bT = (w_b.asDiagonal() * Phi_b_it.leftCols(k1)).transpose();
  // One search object for all iterations: the embedding and the queries change little from
  // one iteration to the next, and it starts from the previous clustering and answer.
  Eigen::MatrixXd emb_a;
  NearestNeighborSearch search;
  auto induced_map = [&](const Eigen::MatrixXd& C, const Eigen::MatrixXd& on_a, const Eigen::MatrixXd& on_b) {
    const Eigen::Index k = C.rows();
    parallel_rows_product(on_a.leftCols(k), C.transpose(), emb_a);
    return search.find(emb_a, on_b.leftCols(k));
  };
  ZoomOutResult r;
  r.C = C_ab.topLeftCorner(k0, k0);
  r.iterated_a = static_cast<int>(Phi_a_it.rows());
  r.iterated_b = static_cast<int>(Phi_b_it.rows());
  int k = k0;
  const int total = schedule.iterations();
  Eigen::VectorXi T;
  for (int it = 0; k < k1; ++it) {
    if (progress) progress(it, total);
    T = induced_map(r.C, Phi_a_it, Phi_b_it);
    k = std::min(k + schedule.step, k1);
    r.C = fmap_from_pointmap_k(T, Phi_a_it, MPhi_bT, k);
  }
  r.T = induced_map(r.C, Phi_a, Phi_b);
  if (progress) progress(total, total);
  return r;
}

void check_zoomout_arguments(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b,
                             const Eigen::VectorXd& mass_b, const ZoomOutSchedule& schedule) {
  const int k0 = schedule.k0, k1 = schedule.k1;
  if (C_ab.rows() < k0 || C_ab.cols() < k0)
    throw InputError("zoomout: the initial map is smaller than k0 = " + std::to_string(k0));
  if (Phi_a.cols() < k1 || Phi_b.cols() < k1)
    throw InputError("zoomout: k1 = " + std::to_string(k1) + " exceeds the basis size (" +
                     std::to_string(std::min(Phi_a.cols(), Phi_b.cols())) + ")");
  if (mass_b.size() != Phi_b.rows()) throw InputError("zoomout: mass_b needs one entry per vertex of b");
}

}  // namespace

ZoomOutResult zoomout(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b,
                      const Eigen::VectorXd& mass_b, const ZoomOutSchedule& schedule,
                      const std::function<void(int, int)>& progress) {
  check_zoomout_arguments(C_ab, Phi_a, Phi_b, mass_b, schedule);
  return run_zoomout(C_ab, Phi_a, Phi_b, mass_b, Phi_a, Phi_b, schedule, progress);
}

ZoomOutResult zoomout(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b,
                      const Eigen::VectorXd& mass_b, const Eigen::MatrixXd& V_a, const Eigen::MatrixXd& V_b,
                      const ZoomOutSchedule& schedule, int samples, const std::function<void(int, int)>& progress) {
  check_zoomout_arguments(C_ab, Phi_a, Phi_b, mass_b, schedule);
  if (samples < 0 || (samples > 0 && samples < schedule.k1))
    throw InputError("zoomout: " + std::to_string(samples) +
                     " samples: need 0 (exact) or at least k1 = " + std::to_string(schedule.k1));
  if (V_a.rows() != Phi_a.rows() || V_b.rows() != Phi_b.rows())
    throw InputError("zoomout: V_a and V_b need one row per vertex of a and of b");
  const bool whole_a = samples == 0 || Phi_a.rows() <= samples, whole_b = samples == 0 || Phi_b.rows() <= samples;
  if (whole_a && whole_b) return run_zoomout(C_ab, Phi_a, Phi_b, mass_b, Phi_a, Phi_b, schedule, progress);
  const int k1 = schedule.k1;
  // The sampled rows of Phi_a and Phi_b (only their first k1 columns are ever used) and the
  // cell masses of b's samples; a shape used whole keeps its full matrices.
  // The two samplings run side by side, one thread each.
  FarthestPointSample sample_a, sample_b;
#pragma omp parallel sections num_threads(2)
  {
#pragma omp section
    {
      if (!whole_a) sample_a = farthest_point_sampling(V_a, samples);
    }
#pragma omp section
    {
      if (!whole_b) sample_b = farthest_point_sampling(V_b, samples);
    }
  }
  Eigen::MatrixXd Phi_a_it;
  if (!whole_a) {
    const Eigen::VectorXi& S_a = sample_a.indices;
    Phi_a_it.resize(S_a.size(), k1);
    for (Eigen::Index i = 0; i < S_a.size(); ++i) Phi_a_it.row(i) = Phi_a.row(S_a(i)).head(k1);
  }
  Eigen::MatrixXd Phi_b_it;
  Eigen::VectorXd w_b;
  if (!whole_b) {
    const FarthestPointSample& s = sample_b;
    Phi_b_it.resize(s.indices.size(), k1);
    for (Eigen::Index i = 0; i < s.indices.size(); ++i) Phi_b_it.row(i) = Phi_b.row(s.indices(i)).head(k1);
    w_b = Eigen::VectorXd::Zero(s.indices.size());
    for (Eigen::Index j = 0; j < s.owner.size(); ++j) w_b(s.owner(j)) += mass_b(j);
  }
  return run_zoomout(C_ab, whole_a ? Phi_a : Phi_a_it, whole_b ? Phi_b : Phi_b_it, whole_b ? mass_b : w_b, Phi_a, Phi_b,
                     schedule, progress);
}

int resolve_zoomout_samples(int samples, int num_vertices_a, int num_vertices_b) {
  if (samples >= 0) return samples;
  return std::max(num_vertices_a, num_vertices_b) <= kZoomOutExactMaxVertices ? 0 : kZoomOutDefaultSamples;
}

}  // namespace gfm
