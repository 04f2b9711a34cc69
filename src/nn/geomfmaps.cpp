#include "gfm/nn/geomfmaps.h"

#include "gfm/util/error.h"

namespace gfm::nn {

template <typename Scalar>
GeomFmaps<Scalar>::OrientedLayer::OrientedLayer(const GeomFmapsConfig& config, const PreparedShape& source,
                                                const PreparedShape& target, const Eigen::MatrixXd& A,
                                                const Eigen::MatrixXd& B)
    : source_(source), target_(target), cols_(orientation_columns(static_cast<int>(A.cols()), config.orient_features)) {
  std::vector<Eigen::MatrixXd> P, Q;
  for (int c : cols_) {
    P.push_back(source.orientation.of(A.col(c)));
    Q.push_back(target.orientation.of(B.col(c)));
  }
  layer_.lambda = config.lambda;
  layer_.weight = config.orient;
  layer_.forward(A, B, source.evals, target.evals, P, Q);
}

template <typename Scalar>
void GeomFmaps<Scalar>::OrientedLayer::backward(const Eigen::MatrixXd& dC, Eigen::MatrixXd& dA,
                                                Eigen::MatrixXd& dB) const {
  std::vector<Eigen::MatrixXd> dP, dQ;
  layer_.backward(dC, dA, dB, dP, dQ);
  for (size_t f = 0; f < cols_.size(); ++f) {
    dA.col(cols_[f]) += source_.orientation.backward(dP[f]);
    dB.col(cols_[f]) += target_.orientation.backward(dQ[f]);
  }
}

template <typename Scalar>
double GeomFmaps<Scalar>::loss(const std::vector<const PreparedShape*>& shapes, const std::vector<Pair>& pairs,
                               const Scalar* params, Scalar* grads, const std::vector<Eigen::Matrix3d>* rotations,
                               const DataParallel* dp, std::optional<std::uint64_t> dropout_seed) {
  if (shapes.empty() || pairs.empty()) throw InputError("GeomFmaps::loss: empty batch");
  GFM_ASSERT(!using_population_, "GeomFmaps::loss: population statistics are for inference only");
  if (rotations && rotations->size() != shapes.size())
    throw InputError("GeomFmaps::loss: one rotation per shape is needed");
  const int num_shapes = static_cast<int>(shapes.size());
  // Everything that can fail is checked here, before the threaded loops.
  for (const PreparedShape* s : shapes)
    if (s->sub.MPhi_sub.cols() != s->evals.size())
      throw InputError("GeomFmaps::loss: a shape's projection and eigenvalues disagree on k");
  for (const Pair& p : pairs) {
    if (p.source < 0 || p.target < 0 || p.source >= num_shapes || p.target >= num_shapes || !p.C_gt)
      throw InputError("GeomFmaps::loss: a pair refers to no shape or has no C_gt");
    if (p.C_gt->rows() != shapes[static_cast<size_t>(p.target)]->evals.size() ||
        p.C_gt->cols() != shapes[static_cast<size_t>(p.source)]->evals.size())
      throw InputError("GeomFmaps::loss: a pair's C_gt is not target k by source k");
  }
  for (const PreparedShape* s : shapes) backbone_->check(*s);
  if (config_.orient > 0)
    for (const PreparedShape* s : shapes)
      if (s->orientation.k() != s->evals.size())
        throw InputError("GeomFmaps::loss: the orientation term needs each shape's operators");
  if (dp && dp->owned.size() != shapes.size())
    throw InputError("GeomFmaps::loss: data-parallel ownership needs one flag per shape");
  if (dp && !dp->pairs_owned.empty() && dp->pairs_owned.size() != pairs.size())
    throw InputError("GeomFmaps::loss: data-parallel pair ownership needs one flag per pair (or none)");
  const bool split_pairs = dp && !dp->pairs_owned.empty();
  std::vector<int> mine;  // the shapes this call runs through the network
  for (int s = 0; s < num_shapes; ++s)
    if (!dp || dp->owned[static_cast<size_t>(s)]) mine.push_back(s);
  if (mine.empty()) throw InputError("GeomFmaps::loss: this process owns no shape of the batch");
  const int num_mine = static_cast<int>(mine.size());
  std::vector<const PreparedShape*> parts;
  std::vector<Eigen::Matrix3d> my_rotations;
  BatchDraw draw;
  for (int s : mine) {
    parts.push_back(shapes[static_cast<size_t>(s)]);
    if (rotations) my_rotations.push_back((*rotations)[static_cast<size_t>(s)]);
    draw.keys.push_back(static_cast<std::uint64_t>(s));
  }
  if (rotations) draw.rotations = &my_rotations;
  draw.training = dropout_seed.has_value();
  draw.seed = dropout_seed.value_or(0);
  phases_ = Phases();
  Stopwatch watch;
  struct AcrossGuard {  // batch norm back to per-call statistics, whatever happens
    Backbone<Scalar>& net;
    ~AcrossGuard() { net.set_across(nullptr); }
  } guard{*backbone_};
  backbone_->set_across(dp && dp->sync_batch_norm ? &dp->sum : nullptr);
  const Matrix<Scalar>& F = backbone_->forward(parts, draw, params);
  const std::vector<Eigen::Index>& offsets = backbone_->offsets();
  phases_.forward = watch.lap();

  // Spectral coefficients of every shape's features: A_s = (M_s Phi_s)_sub^T F_s (k by d).
  std::vector<SpectralProjection<Scalar>> proj(shapes.size());
  std::vector<Eigen::MatrixXd> coef(shapes.size());  // double from here on (spectral.h)
#pragma omp parallel for schedule(dynamic, 1)
  for (int m = 0; m < num_mine; ++m) {
    const size_t su = static_cast<size_t>(mine[static_cast<size_t>(m)]);
    proj[su].forward(coef[su], F, offsets[static_cast<size_t>(m)], shapes[su]->sub.MPhi_sub);
  }
  if (dp) share_coefficients(coef, *dp);
  phases_.coefficients = watch.lap();

  // One regularized solve and loss per pair.
  const int num_pairs = static_cast<int>(pairs.size());
  const double scale = 1.0 / static_cast<double>(num_pairs);
  std::vector<double> losses(pairs.size());
  std::vector<Eigen::MatrixXd> dA(grads ? pairs.size() : 0), dB(grads ? pairs.size() : 0);
#pragma omp parallel for schedule(dynamic, 1)
  for (int i = 0; i < num_pairs; ++i) {
    if (split_pairs && !dp->pairs_owned[static_cast<size_t>(i)]) continue;  // another process's
    const Pair& p = pairs[static_cast<size_t>(i)];
    const size_t a = static_cast<size_t>(p.source), b = static_cast<size_t>(p.target);
    if (config_.orient > 0) {
      OrientedLayer layer(config_, *shapes[a], *shapes[b], coef[a], coef[b]);
      Eigen::MatrixXd dC;
      losses[static_cast<size_t>(i)] = spectral_loss<double>(layer.C(), *p.C_gt, grads ? &dC : nullptr, scale);
      if (grads) layer.backward(dC, dA[static_cast<size_t>(i)], dB[static_cast<size_t>(i)]);
      continue;
    }
    RegularizedFmap<double> layer;
    layer.lambda = config_.lambda;
    const Eigen::MatrixXd& C = layer.forward(coef[a], coef[b], shapes[a]->evals, shapes[b]->evals);
    Eigen::MatrixXd dC;
    losses[static_cast<size_t>(i)] = spectral_loss<double>(C, *p.C_gt, grads ? &dC : nullptr, scale);
    if (grads) layer.backward(dC, dA[static_cast<size_t>(i)], dB[static_cast<size_t>(i)]);
  }
  if (split_pairs) share_pair_results(losses, dA, dB, pairs, coef, *dp);
  phases_.pairs = watch.lap();
  double total = 0;
  for (double l : losses) total += l;

  if (grads) {
    // dL/dF of each shape: its projection times the sum, in pair order, of the
    // coefficient gradients of the pairs it takes part in.
    Matrix<Scalar> dF = Matrix<Scalar>::Zero(F.rows(), F.cols());
#pragma omp parallel for schedule(dynamic, 1)
    for (int m = 0; m < num_mine; ++m) {
      const int s = mine[static_cast<size_t>(m)];
      Eigen::MatrixXd dcoef = Eigen::MatrixXd::Zero(coef[static_cast<size_t>(s)].rows(), F.cols());
      for (int i = 0; i < num_pairs; ++i) {
        if (pairs[static_cast<size_t>(i)].source == s) dcoef += dA[static_cast<size_t>(i)];
        if (pairs[static_cast<size_t>(i)].target == s) dcoef += dB[static_cast<size_t>(i)];
      }
      proj[static_cast<size_t>(s)].backward(&dF, dcoef);  // the shape's own rows only
    }
    backbone_->backward(dF, params, grads);
    phases_.backward = watch.lap();
  }
  return total / static_cast<double>(num_pairs);
}

template <typename Scalar>
Eigen::MatrixXd GeomFmaps<Scalar>::fmap(const PreparedShape& source, const PreparedShape& target,
                                        const Scalar* params) {
  const Eigen::MatrixXd A = coefficients(source, params), B = coefficients(target, params);
  if (config_.orient > 0) return OrientedLayer(config_, source, target, A, B).C();
  return regularized_fmap(A, B, source.evals, target.evals, config_.lambda);
}

template <typename Scalar>
std::vector<std::string> GeomFmaps<Scalar>::batch_norm_names() const {
  std::vector<std::string> names;
  for (const BatchNorm<Scalar>* bn : backbone_->batch_norms()) {
    const auto& specs = layout_.specs();
    const auto it = std::find_if(specs.begin(), specs.end(), [&](const ParamSpec& p) {
      return p.ref.offset == bn->gamma.offset && p.ref.size() == bn->gamma.size();
    });
    const std::string suffix = "/gamma";
    GFM_ASSERT(it != specs.end() && it->name.size() > suffix.size() &&
                   it->name.compare(it->name.size() - suffix.size(), suffix.size(), suffix) == 0,
               "GeomFmaps: a batch norm's gamma is not in the layout");
    names.push_back(it->name.substr(0, it->name.size() - suffix.size()));
  }
  return names;
}

template <typename Scalar>
void GeomFmaps<Scalar>::estimate_population(const std::vector<const PreparedShape*>& shapes, const Scalar* params) {
  if (shapes.empty()) throw InputError("GeomFmaps::estimate_population: no shapes");
  use_population(false);
  std::vector<BatchNorm<Scalar>*> bns = backbone_->batch_norms();
  population_.clear();
  if (bns.empty()) return;  // a backbone without batch norm has no statistics to keep
  std::vector<BatchNormSums> sums(bns.size());
  for (size_t i = 0; i < bns.size(); ++i) bns[i]->observe = &sums[i];
  try {
    for (const PreparedShape* s : shapes) (void)features(*s, params);
  } catch (...) {
    for (BatchNorm<Scalar>* bn : bns) bn->observe = nullptr;
    throw;
  }
  population_.clear();
  for (size_t i = 0; i < bns.size(); ++i) {
    bns[i]->observe = nullptr;
    population_.push_back(sums[i].mean_var());
  }
}

template <typename Scalar>
void GeomFmaps<Scalar>::use_population(bool on) {
  std::vector<BatchNorm<Scalar>*> bns = backbone_->batch_norms();
  GFM_ASSERT(!on || population_.size() == bns.size(), "GeomFmaps::use_population: no population statistics");
  for (size_t i = 0; i < bns.size(); ++i) bns[i]->fixed = on ? &population_[i] : nullptr;
  using_population_ = on;
}

template <typename Scalar>
ModelFile GeomFmaps<Scalar>::to_model_file(const Scalar* params) const {
  ModelFile m = make_model_file(layout_, params, config_to_json(config_));
  if (!config_.kpconv()) m.version = 2;
  backbone_->write_constants(m);
  if (!population_.empty()) {
    const std::vector<std::string> bn_names = batch_norm_names();
    for (size_t i = 0; i < bn_names.size(); ++i) m.constants[bn_names[i] + "/population"] = population_[i];
  }
  return m;
}

template <typename Scalar>
void GeomFmaps<Scalar>::load_model_file(const ModelFile& m, std::vector<Scalar>& params) {
  if (!config_.kpconv() && m.version < 2)
    throw InputError(m.path + ": a " + enum_name(config_.backbone) + " model in a file of format version " +
                     std::to_string(m.version) + " (such models are written as version 2): the file is damaged");
  params.resize(layout_.size());
  copy_weights(m, layout_, params.data());
  backbone_->read_constants(m);
  // Population statistics: all of them or none.
  use_population(false);
  population_.clear();
  const std::vector<std::string> bn_names = batch_norm_names();
  const std::vector<BatchNorm<Scalar>*> bns = backbone_->batch_norms();
  size_t found = 0;
  for (const std::string& name : bn_names) found += m.constants.count(name + "/population");
  if (found == 0) return;
  if (found != bn_names.size())
    throw InputError(m.path + ": model file has population statistics for " + std::to_string(found) + " of its " +
                     std::to_string(bn_names.size()) + " batch norms");
  std::vector<Eigen::MatrixXd> population;
  for (size_t i = 0; i < bn_names.size(); ++i) {
    const Eigen::MatrixXd& mv = m.constants.at(bn_names[i] + "/population");
    if (mv.rows() != 2 || mv.cols() != bns[i]->gamma.cols || (mv.row(1).array() < 0).any())
      throw InputError(m.path + ": population statistics of " + bn_names[i] +
                       " have the wrong shape or a negative variance");
    population.push_back(mv);
  }
  population_ = std::move(population);
}

template <typename Scalar>
void GeomFmaps<Scalar>::share_pair_results(std::vector<double>& losses, std::vector<Eigen::MatrixXd>& dA,
                                           std::vector<Eigen::MatrixXd>& dB, const std::vector<Pair>& pairs,
                                           const std::vector<Eigen::MatrixXd>& coef, const DataParallel& dp) {
  // Slot of pair i: [owner count, loss, dA, dB]; the count must sum to exactly 1.
  const bool with_grads = !dA.empty();
  std::vector<size_t> start(pairs.size() + 1, 0);
  for (size_t i = 0; i < pairs.size(); ++i) {
    size_t len = 2;
    if (with_grads)
      len += static_cast<size_t>(coef[static_cast<size_t>(pairs[i].source)].size() +
                                 coef[static_cast<size_t>(pairs[i].target)].size());
    start[i + 1] = start[i] + len;
  }
  std::vector<double> buffer(start.back(), 0.0);
  for (size_t i = 0; i < pairs.size(); ++i) {
    if (!dp.pairs_owned[i]) continue;
    double* slot = buffer.data() + start[i];
    slot[0] = 1.0;
    slot[1] = losses[i];
    if (with_grads) {
      std::copy(dA[i].data(), dA[i].data() + dA[i].size(), slot + 2);
      std::copy(dB[i].data(), dB[i].data() + dB[i].size(), slot + 2 + dA[i].size());
    }
  }
  dp.sum(buffer);
  for (size_t i = 0; i < pairs.size(); ++i) {
    const double* slot = buffer.data() + start[i];
    GFM_ASSERT(slot[0] == 1.0, "GeomFmaps::loss: a pair of the batch has no single owner among the processes");
    losses[i] = slot[1];
    if (with_grads) {
      const Eigen::MatrixXd& A = coef[static_cast<size_t>(pairs[i].source)];
      const Eigen::MatrixXd& B = coef[static_cast<size_t>(pairs[i].target)];
      dA[i] = Eigen::Map<const Eigen::MatrixXd>(slot + 2, A.rows(), A.cols());
      dB[i] = Eigen::Map<const Eigen::MatrixXd>(slot + 2 + A.size(), B.rows(), B.cols());
    }
  }
}

template <typename Scalar>
void GeomFmaps<Scalar>::share_coefficients(std::vector<Eigen::MatrixXd>& coef, const DataParallel& dp) {
  Eigen::Index rows = 0, cols = 0;
  for (size_t s = 0; s < coef.size(); ++s)
    if (dp.owned[s]) rows = coef[s].rows(), cols = coef[s].cols();
  std::vector<double> buffer(coef.size() * static_cast<size_t>(rows * cols + 2), 0.0);
  const size_t stride = static_cast<size_t>(rows * cols + 2);
  for (size_t s = 0; s < coef.size(); ++s)
    if (dp.owned[s]) {
      buffer[s * stride] = static_cast<double>(rows);
      buffer[s * stride + 1] = static_cast<double>(cols);
      std::copy(coef[s].data(), coef[s].data() + rows * cols,
                buffer.begin() + static_cast<std::ptrdiff_t>(s * stride + 2));
    }
  dp.sum(buffer);
  for (size_t s = 0; s < coef.size(); ++s) {
    GFM_ASSERT(buffer[s * stride] == static_cast<double>(rows) && buffer[s * stride + 1] == static_cast<double>(cols),
               "GeomFmaps::loss: a shape of the batch has no single owner among the processes");
    coef[s] = Eigen::Map<const Eigen::MatrixXd>(buffer.data() + s * stride + 2, rows, cols);
  }
}

template class GeomFmaps<float>;
template class GeomFmaps<double>;

}  // namespace gfm::nn
