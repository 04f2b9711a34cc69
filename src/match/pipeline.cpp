#include "gfm/match/pipeline.h"

#include <algorithm>
#include <chrono>

#include "gfm/fmaps/fmap.h"
#include "gfm/fmaps/orientation.h"
#include "gfm/match/refine.h"
#include "gfm/mesh/orientation.h"
#include "gfm/spectral/descriptors.h"
#include "gfm/util/error.h"
#include "util/clock.h"
#include "util/finite.h"

namespace gfm {

void validate_match_options(const MatchOptions& o, int basis_size) {
  if (o.k < 2) throw InputError("--k must be at least 2 (got " + std::to_string(o.k) + ")");
  if (o.k > basis_size)
    throw InputError("--k " + std::to_string(o.k) + " exceeds the " + std::to_string(basis_size) +
                     " stored eigenpairs (raise --k-store)");
  if (o.num_descriptors < 1) throw InputError("--num-descriptors must be positive");
  if (o.lambda < 0) throw InputError("--lambda must be non-negative");
  if (!(o.orient >= 0)) throw InputError("--orient must be non-negative");
  if (o.orient_descriptors < 1) throw InputError("--orient-descriptors must be positive");
  if (o.zoomout) {
    if (o.schedule.k0 > o.k)
      throw InputError("ZoomOut starts at k0 = " + std::to_string(o.schedule.k0) +
                       " but the initial map has k = " + std::to_string(o.k));
    if (o.schedule.k1 > basis_size)
      throw InputError("ZoomOut ends at k1 = " + std::to_string(o.schedule.k1) + " but only " +
                       std::to_string(basis_size) + " eigenpairs are stored (raise --k-store)");
    validate_zoomout_samples(o);
  }
}

Eigen::MatrixXd pipeline_descriptors(const Shape& shape, const MatchOptions& o) {
  Eigen::MatrixXd F;
  if (o.descriptors == DescriptorType::Wks) {
    F = wave_kernel_signature(shape.basis, o.num_descriptors, o.descriptor_eigs);
  } else if (o.descriptors == DescriptorType::Hks) {
    F = heat_kernel_signature(shape.basis, o.num_descriptors, o.descriptor_eigs);
  } else {
    const Eigen::MatrixXd w = wave_kernel_signature(shape.basis, o.num_descriptors, o.descriptor_eigs);
    const Eigen::MatrixXd h = heat_kernel_signature(shape.basis, o.num_descriptors, o.descriptor_eigs);
    F.resize(w.rows(), w.cols() + h.cols());
    F << w, h;
  }
  normalize_descriptor_columns(F, shape.mass);
  return F;
}

std::vector<Eigen::MatrixXd> pipeline_orientation_operators(const Shape& shape, const Eigen::MatrixXd& F, int k,
                                                            int count, int* reoriented) {
  const FaceOrientation orientation = orient_faces(shape.mesh, shape.label());
  if (reoriented) *reoriented += orientation.faces_reversed;
  const OrientationOperators ops(shape.mesh, shape.basis.evecs.leftCols(k), orientation.sign);
  std::vector<Eigen::MatrixXd> out;
  for (int col : orientation_columns(static_cast<int>(F.cols()), count)) out.push_back(ops.of(F.col(col)));
  return out;
}

MatchResult match_shapes(const Shape& s1, const Shape& s2, const MatchOptions& o, const ProgressFn& progress) {
  validate_match_options(o, std::min(s1.basis.size(), s2.basis.size()));
  MatchResult r;
  auto t0 = std::chrono::steady_clock::now();
  if (progress) progress("descriptors", 0, 1);
  const Eigen::MatrixXd F1 = pipeline_descriptors(s1, o);
  const Eigen::MatrixXd F2 = pipeline_descriptors(s2, o);
  require_finite(F1, s1.name + ": descriptors");
  require_finite(F2, s2.name + ": descriptors");
  const Eigen::MatrixXd Phi1 = s1.basis.evecs.leftCols(o.k), Phi2 = s2.basis.evecs.leftCols(o.k);
  const Eigen::MatrixXd A1 = Phi1.transpose() * s1.mass.asDiagonal() * F1;  // k by d
  const Eigen::MatrixXd A2 = Phi2.transpose() * s2.mass.asDiagonal() * F2;
  r.seconds_descriptors = seconds_since(t0);

  // C21: coefficients on the target (the "from" shape of this map) to the source.
  t0 = std::chrono::steady_clock::now();
  if (progress) progress("functional map", 0, 1);
  if (o.orient > 0) {
    // The map runs from the target (the shape of A2) to the source: P on the target, Q on the source.
    const auto P = pipeline_orientation_operators(s2, F2, o.k, o.orient_descriptors, &r.faces_reoriented);
    const auto Q = pipeline_orientation_operators(s1, F1, o.k, o.orient_descriptors, &r.faces_reoriented);
    r.C21_init = oriented_fmap(A2, A1, s2.basis.evals.head(o.k), s1.basis.evals.head(o.k), o.lambda, P, Q, o.orient);
  } else {
    r.C21_init = regularized_fmap(A2, A1, s2.basis.evals.head(o.k), s1.basis.evals.head(o.k), o.lambda);
  }
  r.seconds_fmap = seconds_since(t0);

  refine_match(r, s1, s2, o, progress);
  return r;
}

}  // namespace gfm
