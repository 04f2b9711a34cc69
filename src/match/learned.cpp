#include "gfm/match/learned.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>

#include "gfm/fmaps/fmap.h"
#include "gfm/fmaps/orientation.h"
#include "gfm/fmaps/pointmap.h"
#include "gfm/match/refine.h"
#include "gfm/nn/geomfmaps.h"
#include "gfm/nn/model_file.h"
#include "gfm/nn/optim.h"
#include "gfm/util/error.h"
#include "util/clock.h"
#include "util/finite.h"

namespace gfm {

struct LearnedModel::Impl {
  nn::GeomFmapsConfig config;
  std::unique_ptr<nn::GeomFmaps<float>> model;
  std::vector<float> params;
  std::string path;
};

LearnedModel::LearnedModel(const std::string& path) : impl_(std::make_unique<Impl>()) {
  const nn::ModelFile file = nn::load_model(path);
  impl_->config = nn::config_from_json(file.config_json, path);
  impl_->model = std::make_unique<nn::GeomFmaps<float>>(impl_->config);
  impl_->model->load_model_file(file, impl_->params);
  impl_->path = path;
}

bool LearnedModel::has_population() const { return impl_->model->has_population(); }

void LearnedModel::use_population(bool on) {
  if (on && !impl_->config.kpconv())
    throw InputError(impl_->path + ": the model's backbone (" + enum_name(impl_->config.backbone) +
                     ") has no batch norm, so --batch-norm population does not apply to it");
  if (on && !has_population())
    throw InputError(impl_->path +
                     ": model has no batch-norm population statistics (trained before they were stored); "
                     "match with each shape's own statistics");
  impl_->model->use_population(on);
}

LearnedModel LearnedModel::adapted(const Shape& source, const Shape& target, const AdaptOptions& o,
                                   AdaptReport* report) const {
  if (o.steps < 0) throw InputError("adaptation: the number of steps must be >= 0");
  if (!(o.lr > 0)) throw InputError("adaptation: the learning rate must be > 0");
  if (o.steps > 0 && impl_->model->using_population())
    throw InputError(impl_->path +
                     ": adaptation changes the weights, and the model's population statistics were measured with "
                     "the weights before it; match an adapted model with each shape's own statistics "
                     "(--batch-norm shape)");
  LearnedModel copy;
  copy.impl_ = std::make_unique<Impl>();
  Impl& c = *copy.impl_;
  c.config = impl_->config;
  c.path = impl_->path;
  c.model = std::make_unique<nn::GeomFmaps<float>>(c.config);
  // The weights, the backbone's constants and the population statistics, through the file's form.
  c.model->load_model_file(impl_->model->to_model_file(impl_->params.data()), c.params);
  if (o.steps == 0) {
    c.model->use_population(impl_->model->using_population());
    return copy;
  }
  c.model->set_loss_weights(nn::LossWeights::unsupervised());
  const nn::PreparedShape a = nn::prepare_shape(source, c.config), b = nn::prepare_shape(target, c.config);
  std::vector<nn::GeomFmaps<float>::Pair> pairs(1);
  pairs[0].source = 0, pairs[0].target = 1;  // both directions are in the loss
  nn::AdamOptions ao;
  ao.schedule = nn::LrSchedule::constant(o.lr);
  nn::Adam<float> adam(c.model->layout(), ao);
  std::vector<float> grads(c.params.size());
  if (report) report->loss_before = c.model->loss({&a, &b}, pairs, c.params.data());
  for (int step = 0; step < o.steps; ++step) {
    std::fill(grads.begin(), grads.end(), 0.0f);
    std::optional<std::uint64_t> dropout;
    if (!c.config.kpconv()) dropout = o.seed * 0x9E3779B97F4A7C15ull + static_cast<std::uint64_t>(step);
    const double l = c.model->loss({&a, &b}, pairs, c.params.data(), grads.data(), nullptr, nullptr, dropout);
    if (!std::isfinite(l))
      throw NumericalError("adaptation to " + source.name + " -> " + target.name + ": the loss is not finite at step " +
                           std::to_string(step));
    adam.step(c.params.data(), grads.data(), c.params.size());
  }
  if (report) {
    report->loss_after = c.model->loss({&a, &b}, pairs, c.params.data());
    if (!std::isfinite(report->loss_before) || !std::isfinite(report->loss_after))
      throw NumericalError("adaptation to " + source.name + " -> " + target.name + ": the loss is not finite");
  }
  c.model->use_population(impl_->model->using_population());
  return copy;
}

LearnedModel::~LearnedModel() = default;
LearnedModel::LearnedModel(LearnedModel&&) noexcept = default;
LearnedModel& LearnedModel::operator=(LearnedModel&&) noexcept = default;

const nn::GeomFmapsConfig& LearnedModel::config() const { return impl_->config; }
int LearnedModel::k() const { return impl_->config.k; }

Eigen::MatrixXd LearnedModel::coefficients(const Shape& shape) const {
  return impl_->model->coefficients(nn::prepare_shape(shape, impl_->config), impl_->params.data());
}

Eigen::MatrixXd LearnedModel::vertex_features(const Shape& shape) const {
  const nn::PreparedShape p = nn::prepare_shape(shape, impl_->config);
  const nn::Matrix<float> F = impl_->model->features(p, impl_->params.data());
  const Eigen::VectorXi& of = p.sub.assignment;
  Eigen::MatrixXd out(of.size(), F.cols());
  for (Eigen::Index v = 0; v < of.size(); ++v) out.row(v) = F.row(of(v)).cast<double>();
  return out;
}

Eigen::MatrixXd LearnedModel::fmap21(const Shape& source, const Eigen::MatrixXd& A1, const Shape& target,
                                     const Eigen::MatrixXd& A2) const {
  const int k = impl_->config.k;
  if (A1.rows() != k || A2.rows() != k || A1.cols() != A2.cols())
    throw InputError("LearnedModel::fmap21: coefficients of the wrong shape");
  const nn::GeomFmapsConfig& c = impl_->config;
  if (c.orient > 0) {
    // The layer runs from the target (A2) to the source (A1), as in training's pairs.
    const SpectralOrientation from = nn::shape_orientation(target, k), to = nn::shape_orientation(source, k);
    std::vector<Eigen::MatrixXd> P, Q;
    for (int col : orientation_columns(static_cast<int>(A1.cols()), c.orient_features)) {
      P.push_back(from.of(A2.col(col)));
      Q.push_back(to.of(A1.col(col)));
    }
    return oriented_fmap(A2, A1, target.basis.evals.head(k), source.basis.evals.head(k), c.lambda, P, Q, c.orient);
  }
  return regularized_fmap(A2, A1, target.basis.evals.head(k), source.basis.evals.head(k), c.lambda);
}

namespace {

// The checks both extractions make before any work: the bases the model and ZoomOut need.
void check_bases(const Shape& s1, const Shape& s2, const LearnedModel& model, const MatchOptions& o) {
  const int k = model.k(), needed = model.config().eigs_needed();
  if (s1.basis.size() < needed || s2.basis.size() < needed)
    throw InputError("the model needs bases of at least " + std::to_string(needed) + " eigenpairs (--k-store)");
  if (o.zoomout && (o.schedule.k0 > k))
    throw InputError("ZoomOut must start at most at the model's k = " + std::to_string(k) + " (schedule " +
                     o.schedule.to_string() + ")");
  if (o.zoomout && (s1.basis.size() < o.schedule.k1 || s2.basis.size() < o.schedule.k1))
    throw InputError("ZoomOut up to " + std::to_string(o.schedule.k1) +
                     " needs that many stored eigenpairs (--k-store)");
}

// A pair from what the network gives each shape (per_shape: its coefficients or its vertex
// features), then the extraction from those (match): the time of the network goes into
// seconds_descriptors.
template <typename PerShape, typename Match>
MatchResult learned_pair(const Shape& s1, const Shape& s2, const LearnedModel& model, const MatchOptions& o,
                         const ProgressFn& progress, PerShape per_shape, Match match) {
  if (progress) progress("learned features", 0, 1);
  check_bases(s1, s2, model, o);
  const auto t0 = std::chrono::steady_clock::now();
  const Eigen::MatrixXd X1 = per_shape(s1), X2 = per_shape(s2);
  const double features = seconds_since(t0);
  MatchResult r = match(X1, X2);
  r.seconds_descriptors = features;
  return r;
}

}  // namespace

MatchResult match_shapes_with_model(const Shape& s1, const Shape& s2, const LearnedModel& model, const MatchOptions& o,
                                    const ProgressFn& progress) {
  return learned_pair(
      s1, s2, model, o, progress, [&](const Shape& s) { return model.coefficients(s); },
      [&](const Eigen::MatrixXd& A1, const Eigen::MatrixXd& A2) {
        return match_shapes_with_model(s1, A1, s2, A2, model, o, progress);
      });
}

MatchResult match_shapes_with_model(const Shape& s1, const Eigen::MatrixXd& A1, const Shape& s2,
                                    const Eigen::MatrixXd& A2, const LearnedModel& model, const MatchOptions& o,
                                    const ProgressFn& progress) {
  check_bases(s1, s2, model, o);
  require_finite(A1, s1.name + ": learned feature coefficients");
  require_finite(A2, s2.name + ": learned feature coefficients");
  MatchResult r;
  auto t0 = std::chrono::steady_clock::now();
  if (progress) progress("functional map", 0, 1);
  r.C21_init = model.fmap21(s1, A1, s2, A2);
  r.seconds_fmap = seconds_since(t0);
  refine_match(r, s1, s2, o, progress);
  return r;
}

MatchResult match_shapes_by_features(const Shape& s1, const Shape& s2, const LearnedModel& model, const MatchOptions& o,
                                     const ProgressFn& progress) {
  return learned_pair(
      s1, s2, model, o, progress, [&](const Shape& s) { return model.vertex_features(s); },
      [&](const Eigen::MatrixXd& F1, const Eigen::MatrixXd& F2) {
        return match_shapes_by_features(s1, F1, s2, F2, model, o, progress);
      });
}

MatchResult match_shapes_by_features(const Shape& s1, const Eigen::MatrixXd& F1, const Shape& s2,
                                     const Eigen::MatrixXd& F2, const LearnedModel& model, const MatchOptions& o,
                                     const ProgressFn& progress) {
  check_bases(s1, s2, model, o);
  if (F1.rows() != s1.num_vertices() || F2.rows() != s2.num_vertices())
    throw InputError("match_shapes_by_features: features need one row per vertex");
  MatchResult r;
  auto t0 = std::chrono::steady_clock::now();
  if (progress) progress("feature point map", 0, 1);
  const Eigen::VectorXi T12 = pointmap_from_features(F1, F2);
  const int k = o.zoomout ? o.schedule.k0 : model.k();
  // T12 is T_ba with b the source: its map C_ab carries target coefficients to the source's.
  r.C21_init = fmap_from_pointmap(T12, s2.basis.evecs, s1.basis.evecs, s1.mass, k, k);
  r.seconds_fmap = seconds_since(t0);
  if (o.zoomout) {
    refine_match(r, s1, s2, o, progress);
  } else {
    r.C21 = r.C21_init;
    r.T12 = T12;
  }
  return r;
}

}  // namespace gfm
