#include "gfm/nn/geomfmaps.h"

#include <Eigen/QR>
#include <utility>

#include "gfm/fmaps/structural_losses.h"
#include "gfm/spatial/farthest_point.h"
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
GeomFmaps<Scalar>::PairLayer::PairLayer(const GeomFmapsConfig& config, const PreparedShape& source,
                                        const PreparedShape& target, const Eigen::MatrixXd& A,
                                        const Eigen::MatrixXd& B) {
  if (config.orient > 0) {
    oriented_.emplace(config, source, target, A, B);
    return;
  }
  plain_.lambda = config.lambda;
  plain_.forward(A, B, source.evals, target.evals);
}

template <typename Scalar>
void GeomFmaps<Scalar>::PairLayer::backward(const Eigen::MatrixXd& dC, Eigen::MatrixXd& dA, Eigen::MatrixXd& dB) const {
  if (oriented_)
    oriented_->backward(dC, dA, dB);
  else
    plain_.backward(dC, dA, dB);
}

template <typename Scalar>
void GeomFmaps<Scalar>::set_loss_weights(const LossWeights& w) {
  if (!(w.supervised >= 0 && w.bijectivity >= 0 && w.orthogonality >= 0 && w.laplacian >= 0 && w.coupling >= 0))
    throw InputError("GeomFmaps: the loss's weights must be >= 0");
  if (!(w.supervised > 0) && !w.structural()) throw InputError("GeomFmaps: every term of the loss has weight 0");
  if (!(w.coupling_temperature > 0)) throw InputError("GeomFmaps: the coupling term's temperature must be > 0");
  if (w.coupling_samples < 1) throw InputError("GeomFmaps: the coupling term needs at least one sample per shape");
  weights_ = w;
}

template <typename Scalar>
typename GeomFmaps<Scalar>::CouplingShape GeomFmaps<Scalar>::coupling_samples(const PreparedShape& s) const {
  CouplingShape c;
  c.rows = farthest_point_sampling(s.sub.points, weights_.coupling_samples).indices;
  const Eigen::Index m = c.rows.size();
  c.Phi.resize(m, s.sub.Phi_sub.cols());
  for (Eigen::Index i = 0; i < m; ++i) c.Phi.row(i) = s.sub.Phi_sub.row(c.rows(i));
  c.Phi_pinv = c.Phi.completeOrthogonalDecomposition().pseudoInverse();
  return c;
}

template <typename Scalar>
void GeomFmaps<Scalar>::coupling_features(CouplingShape& c, const Matrix<Scalar>& F, Eigen::Index offset) const {
  const Eigen::Index m = c.rows.size();
  c.F.resize(m, F.cols());
  for (Eigen::Index i = 0; i < m; ++i) c.F.row(i) = F.row(offset + c.rows(i)).template cast<double>();
  c.F_unit = normalize_rows(c.F);
}

template <typename Scalar>
double GeomFmaps<Scalar>::pair_loss(const Pair& p, const PreparedShape& source, const PreparedShape& target,
                                    const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const CouplingShape* ca,
                                    const CouplingShape* cb, double scale, LossParts& parts, PairGrads* g) const {
  const LossWeights& w = weights_;
  const PairLayer ab(config_, source, target, A, B);
  Eigen::MatrixXd dC_ab, dC_ba;  // scale times the gradient of the pair's loss in C_ab and C_ba
  double loss = 0;
  if (w.supervised > 0) {
    parts.supervised = spectral_loss<double>(ab.C(), *p.C_gt, g ? &dC_ab : nullptr, scale * w.supervised);
    loss += w.supervised * parts.supervised;
  }
  if (w.structural()) {
    const PairLayer ba(config_, target, source, B, A);
    const Eigen::MatrixXd &C_ab = ab.C(), &C_ba = ba.C();
    Eigen::MatrixXd g_ab, g_ba, g_fa, g_fb;  // one term's gradients, unweighted
    auto add = [&](double weight, double value, double& part) {
      part = value;
      loss += weight * value;
      if (!g) return;
      if (dC_ab.size() == 0) dC_ab.setZero(C_ab.rows(), C_ab.cols());
      if (dC_ba.size() == 0) dC_ba.setZero(C_ba.rows(), C_ba.cols());
      if (g_ab.size() > 0) dC_ab += (scale * weight) * g_ab;
      if (g_ba.size() > 0) dC_ba += (scale * weight) * g_ba;
      for (auto [from, to] : {std::pair<Eigen::MatrixXd*, Eigen::MatrixXd*>{&g_fa, &g->dFa}, {&g_fb, &g->dFb}}) {
        if (from->size() == 0) continue;
        if (to->size() == 0) to->setZero(from->rows(), from->cols());
        *to += (scale * weight) * *from;
      }
      g_ab.resize(0, 0), g_ba.resize(0, 0), g_fa.resize(0, 0), g_fb.resize(0, 0);
    };
    Eigen::MatrixXd* gab = g ? &g_ab : nullptr;
    Eigen::MatrixXd* gba = g ? &g_ba : nullptr;
    if (w.bijectivity > 0)
      add(w.bijectivity, bijectivity_loss(C_ab, C_ba, gab, gba) + bijectivity_loss(C_ba, C_ab, gba, gab),
          parts.bijectivity);
    if (w.orthogonality > 0)
      add(w.orthogonality, orthogonality_loss(C_ab, gab) + orthogonality_loss(C_ba, gba), parts.orthogonality);
    if (w.laplacian > 0)
      add(w.laplacian,
          laplacian_commutativity_loss(C_ab, source.evals, target.evals, gab) +
              laplacian_commutativity_loss(C_ba, target.evals, source.evals, gba),
          parts.laplacian);
    if (w.coupling > 0) {
      // a -> b: Pi_ba from b's features against a's; b -> a the other way. Each feature set
      // gets its gradient from both directions.
      Eigen::MatrixXd* gfa = g ? &g_fa : nullptr;
      Eigen::MatrixXd* gfb = g ? &g_fb : nullptr;
      const double tau = w.coupling_temperature;
      add(w.coupling,
          coupling_loss(C_ab, ca->F_unit, cb->F_unit, ca->Phi, cb->Phi_pinv, tau, gab, gfa, gfb) +
              coupling_loss(C_ba, cb->F_unit, ca->F_unit, cb->Phi, ca->Phi_pinv, tau, gba, gfb, gfa),
          parts.coupling);
    }
    if (g) ba.backward(dC_ba, g->dB, g->dA);
  }
  if (g && dC_ab.size() > 0) ab.backward(dC_ab, g->dA, g->dB);
  return loss;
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
  for (const PreparedShape* s : shapes) {
    if (s->sub.MPhi_sub.cols() != s->evals.size())
      throw InputError("GeomFmaps::loss: a shape's projection and eigenvalues disagree on k");
    if (weights_.coupling > 0 && (s->sub.points.rows() == 0 || s->sub.Phi_sub.cols() != s->evals.size() ||
                                  s->sub.Phi_sub.rows() != s->sub.points.rows()))
      throw InputError("GeomFmaps::loss: the coupling term needs each shape's points and its basis there");
  }
  for (const Pair& p : pairs) {
    if (p.source < 0 || p.target < 0 || p.source >= num_shapes || p.target >= num_shapes)
      throw InputError("GeomFmaps::loss: a pair refers to no shape");
    if (!(weights_.supervised > 0)) continue;
    if (!p.C_gt) throw InputError("GeomFmaps::loss: a pair has no C_gt, which the supervised term needs");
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

  // Each pair's solves and loss.
  // The coupling term's samples of every shape, with the features there of this process's
  // shapes, then of all of them.
  std::vector<CouplingShape> coupling(weights_.coupling > 0 ? shapes.size() : 0);
  if (weights_.coupling > 0) {
#pragma omp parallel for schedule(dynamic, 1)
    for (int s = 0; s < num_shapes; ++s)
      coupling[static_cast<size_t>(s)] = coupling_samples(*shapes[static_cast<size_t>(s)]);
#pragma omp parallel for schedule(dynamic, 1)
    for (int m = 0; m < num_mine; ++m) {
      const size_t su = static_cast<size_t>(mine[static_cast<size_t>(m)]);
      coupling_features(coupling[su], F, offsets[static_cast<size_t>(m)]);
    }
    if (dp) share_coupling_features(coupling, F.cols(), *dp);
  }

  const int num_pairs = static_cast<int>(pairs.size());
  const double scale = 1.0 / static_cast<double>(num_pairs);
  std::vector<double> losses(pairs.size());
  std::vector<LossParts> pair_parts(pairs.size());
  std::vector<PairGrads> pair_grads(grads ? pairs.size() : 0);
#pragma omp parallel for schedule(dynamic, 1)
  for (int i = 0; i < num_pairs; ++i) {
    const size_t iu = static_cast<size_t>(i);
    if (split_pairs && !dp->pairs_owned[iu]) continue;  // another process's
    const Pair& p = pairs[iu];
    const size_t a = static_cast<size_t>(p.source), b = static_cast<size_t>(p.target);
    const bool c = !coupling.empty();
    losses[iu] = pair_loss(p, *shapes[a], *shapes[b], coef[a], coef[b], c ? &coupling[a] : nullptr,
                           c ? &coupling[b] : nullptr, scale, pair_parts[iu], grads ? &pair_grads[iu] : nullptr);
  }
  if (split_pairs) share_pair_results(losses, pair_parts, pair_grads, pairs, coef, coupling, *dp);
  phases_.pairs = watch.lap();
  parts_ = LossParts();
  for (const LossParts& q : pair_parts) {
    parts_.supervised += q.supervised * scale;
    parts_.bijectivity += q.bijectivity * scale;
    parts_.orthogonality += q.orthogonality * scale;
    parts_.laplacian += q.laplacian * scale;
    parts_.coupling += q.coupling * scale;
  }
  double total = 0;
  for (double l : losses) total += l;

  if (grads) {
    // dL/dF of each shape: its projection times the sum, in pair order, of the
    // coefficient gradients of the pairs it takes part in.
    Matrix<Scalar> dF = Matrix<Scalar>::Zero(F.rows(), F.cols());
#pragma omp parallel for schedule(dynamic, 1)
    for (int m = 0; m < num_mine; ++m) {
      const int s = mine[static_cast<size_t>(m)];
      const size_t su = static_cast<size_t>(s);
      Eigen::MatrixXd dcoef = Eigen::MatrixXd::Zero(coef[su].rows(), F.cols());
      Eigen::MatrixXd dunit;  // the coupling term's gradient in the shape's scaled sampled features
      if (!coupling.empty()) dunit.setZero(coupling[su].F.rows(), F.cols());
      for (int i = 0; i < num_pairs; ++i) {
        const Pair& p = pairs[static_cast<size_t>(i)];
        const PairGrads& pg = pair_grads[static_cast<size_t>(i)];
        if (p.source == s) dcoef += pg.dA;
        if (p.target == s) dcoef += pg.dB;
        if (!coupling.empty() && p.source == s) dunit += pg.dFa;
        if (!coupling.empty() && p.target == s) dunit += pg.dFb;
      }
      proj[su].backward(&dF, dcoef);  // the shape's own rows only
      if (!coupling.empty()) {
        const Eigen::MatrixXd dsampled = normalize_rows_backward(coupling[su].F, dunit);
        const Eigen::Index offset = offsets[static_cast<size_t>(m)];
        for (Eigen::Index r = 0; r < dsampled.rows(); ++r)
          dF.row(offset + coupling[su].rows(r)) += dsampled.row(r).template cast<Scalar>();
      }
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
void GeomFmaps<Scalar>::share_pair_results(std::vector<double>& losses, std::vector<LossParts>& parts,
                                           std::vector<PairGrads>& grads, const std::vector<Pair>& pairs,
                                           const std::vector<Eigen::MatrixXd>& coef,
                                           const std::vector<CouplingShape>& coupling, const DataParallel& dp) {
  // Slot of pair i: [owner count, loss, its 5 parts, dA, dB, and with the coupling term dFa,
  // dFb]; the count must sum to exactly 1.
  constexpr size_t head = 7;
  const bool with_grads = !grads.empty(), with_features = with_grads && !coupling.empty();
  auto size_of = [](const Eigen::MatrixXd& M) { return static_cast<size_t>(M.size()); };
  std::vector<size_t> start(pairs.size() + 1, 0);
  for (size_t i = 0; i < pairs.size(); ++i) {
    const size_t a = static_cast<size_t>(pairs[i].source), b = static_cast<size_t>(pairs[i].target);
    size_t len = head;
    if (with_grads) len += size_of(coef[a]) + size_of(coef[b]);
    if (with_features) len += size_of(coupling[a].F_unit) + size_of(coupling[b].F_unit);
    start[i + 1] = start[i] + len;
  }
  std::vector<double> buffer(start.back(), 0.0);
  for (size_t i = 0; i < pairs.size(); ++i) {
    if (!dp.pairs_owned[i]) continue;
    double* slot = buffer.data() + start[i];
    slot[0] = 1.0;
    slot[1] = losses[i];
    slot[2] = parts[i].supervised;
    slot[3] = parts[i].bijectivity;
    slot[4] = parts[i].orthogonality;
    slot[5] = parts[i].laplacian;
    slot[6] = parts[i].coupling;
    if (with_grads) {
      double* at = slot + head;
      for (const Eigen::MatrixXd* M : {&grads[i].dA, &grads[i].dB, &grads[i].dFa, &grads[i].dFb}) {
        if (M->size() == 0) continue;  // the feature gradients without the coupling term
        at = std::copy(M->data(), M->data() + M->size(), at);
      }
      GFM_ASSERT(at == buffer.data() + start[i + 1], "GeomFmaps::loss: a pair's gradients are not of the slot's size");
    }
  }
  dp.sum(buffer);
  for (size_t i = 0; i < pairs.size(); ++i) {
    const double* slot = buffer.data() + start[i];
    GFM_ASSERT(slot[0] == 1.0, "GeomFmaps::loss: a pair of the batch has no single owner among the processes");
    losses[i] = slot[1];
    parts[i] = LossParts{slot[2], slot[3], slot[4], slot[5], slot[6]};
    if (with_grads) {
      const size_t a = static_cast<size_t>(pairs[i].source), b = static_cast<size_t>(pairs[i].target);
      const double* at = slot + head;
      auto take = [&](Eigen::MatrixXd& M, const Eigen::MatrixXd& like) {
        M = Eigen::Map<const Eigen::MatrixXd>(at, like.rows(), like.cols());
        at += like.size();
      };
      take(grads[i].dA, coef[a]);
      take(grads[i].dB, coef[b]);
      if (with_features) {
        take(grads[i].dFa, coupling[a].F_unit);
        take(grads[i].dFb, coupling[b].F_unit);
      }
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

template <typename Scalar>
void GeomFmaps<Scalar>::share_coupling_features(std::vector<CouplingShape>& coupling, Eigen::Index width,
                                                const DataParallel& dp) {
  // Shape s's part: [owner count, its m_s by width scaled features]; m_s is known everywhere.
  std::vector<size_t> start(coupling.size() + 1, 0);
  for (size_t s = 0; s < coupling.size(); ++s)
    start[s + 1] = start[s] + 1 + static_cast<size_t>(coupling[s].rows.size() * width);
  std::vector<double> buffer(start.back(), 0.0);
  for (size_t s = 0; s < coupling.size(); ++s)
    if (dp.owned[s]) {
      buffer[start[s]] = 1.0;
      const Eigen::MatrixXd& U = coupling[s].F_unit;
      GFM_ASSERT(U.rows() == coupling[s].rows.size() && U.cols() == width,
                 "GeomFmaps::loss: a shape's sampled features are not of its samples' size");
      std::copy(U.data(), U.data() + U.size(), buffer.begin() + static_cast<std::ptrdiff_t>(start[s] + 1));
    }
  dp.sum(buffer);
  for (size_t s = 0; s < coupling.size(); ++s) {
    GFM_ASSERT(buffer[start[s]] == 1.0,
               "GeomFmaps::loss: a shape of the batch has no single owner among the processes");
    coupling[s].F_unit =
        Eigen::Map<const Eigen::MatrixXd>(buffer.data() + start[s] + 1, coupling[s].rows.size(), width);
  }
}

template class GeomFmaps<float>;
template class GeomFmaps<double>;

}  // namespace gfm::nn
