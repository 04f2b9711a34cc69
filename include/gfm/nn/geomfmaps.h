// The whole learned model of the paper: KPConv features -> projection on the bases ->
// regularized functional-map layer -> spectral loss, with the gradient of that loss for
// every weight (method.md). One call gives the loss of a batch of pairs, with or without
// its gradient; another gives the functional map of a test pair.
//
// A shape enters as a PreparedShape: its level-0 points (the normalized mesh's vertices
// grid-subsampled at dl), the carried basis rows Phi_sub and (M Phi)_sub for the first k
// eigenpairs, its pyramid and its first k eigenvalues. Preparing is done once per shape.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "gfm/fmaps/fmap.h"
#include "gfm/fmaps/orientation.h"
#include "gfm/nn/kpfcnn.h"
#include "gfm/nn/model_file.h"
#include "gfm/nn/params.h"
#include "gfm/nn/spectral.h"
#include "gfm/pointcloud/pyramid.h"
#include "gfm/pointcloud/subsample.h"
#include "gfm/spectral/shape.h"
#include "gfm/util/error.h"
#include "gfm/util/stopwatch.h"

namespace gfm::nn {

struct GeomFmapsConfig {
  NetworkConfig network;     // widths (one per pyramid level), out_features, K, kernel seed, dl
  int k = 30;                // size of the functional map (k by k)
  double lambda = 1e-3;      // Laplacian regularization of the layer; 0 = the old (FMNet) layer
  double orient = 0;         // relative weight of the orientation-preserving term (fmap.h
                             // OrientedFmap); 0 = off, which is also what a model file without
                             // the field (one written before the term existed) means
  int orient_features = 16;  // learned features whose orientation operators enter the term
                             // (evenly spaced over the out_features columns)
  NeighborLimits limits;     // per-level neighbour limits (calibrated on a dataset); empty = none
  int levels() const { return network.levels(); }
};

// JSON text of a configuration, and back. from_json throws InputError naming `where` (a
// file, an option) and the field at fault; fields left out keep their defaults.
std::string config_to_json(const GeomFmapsConfig& config);
GeomFmapsConfig config_from_json(const std::string& json, const std::string& where);

struct PreparedShape {
  std::string name;
  SubsampledShape sub;              // level-0 points (n by 3), Phi_sub and MPhi_sub (n by k)
  Pyramid pyramid;                  // levels() levels, cropped to config.limits
  Eigen::VectorXd evals;            // the first k eigenvalues
  SpectralOrientation orientation;  // operators of the first k eigenfunctions (config.orient > 0)
  int size() const { return static_cast<int>(sub.points.rows()); }
};

// The orientation operators of a shape's first k eigenfunctions, with its faces wound
// outwards (orient_faces; throws InputError for a surface that cannot be oriented).
SpectralOrientation shape_orientation(const Shape& shape, int k);

// From a shape (normalized mesh and its basis with at least k eigenpairs). Throws
// InputError when the basis is too small.
PreparedShape prepare_shape(const Shape& shape, const GeomFmapsConfig& config);
// Same, with the shape's vertices replaced by V (a moved copy of shape.mesh.V: training's
// scaling and noise), keeping its basis and mass. The orientation operators do not depend
// on V: pass the shape's, when already computed, to skip computing them again.
PreparedShape prepare_shape(const Shape& shape, const Eigen::MatrixXd& V, const GeomFmapsConfig& config,
                            const SpectralOrientation* orientation = nullptr);

// The pyramid of the shape without any crop (for calibrate_neighbor_limits).
Pyramid uncropped_pyramid(const Shape& shape, const GeomFmapsConfig& config);

// Input features of a level-0 point cloud: rows [1, x, y, z].
template <typename Scalar>
Matrix<Scalar> input_features(const Eigen::MatrixXd& points) {
  Matrix<Scalar> x(points.rows(), 4);
  x.col(0).setOnes();
  x.rightCols(3) = points.cast<Scalar>();
  return x;
}

template <typename Scalar>
class GeomFmaps {
 public:
  // A training pair of a batch: indices into the batch's shapes, and C_gt (k by k,
  // target by source, method.md: C_gt = Phi2[vts2]^+ Phi1[vts1]).
  struct Pair {
    int source = 0;
    int target = 0;
    const Eigen::MatrixXd* C_gt = nullptr;
  };

  explicit GeomFmaps(const GeomFmapsConfig& config) : config_(config), net_(config.network, layout_) {
    if (config.k < 1) throw InputError("GeomFmaps: k must be positive");
    if (config.lambda < 0) throw InputError("GeomFmaps: lambda must be >= 0");
  }

  // Not copyable: the network's layers hold pointers into the model (population statistics).
  GeomFmaps(const GeomFmaps&) = delete;
  GeomFmaps& operator=(const GeomFmaps&) = delete;

  const GeomFmapsConfig& config() const { return config_; }
  const ParamLayout& layout() const { return layout_; }
  std::size_t num_params() const { return layout_.size(); }
  KPFCNN<Scalar>& network() { return net_; }
  const KPFCNN<Scalar>& network() const { return net_; }

  // Mean spectral loss over `pairs`. All the batch's shapes go through the network in one
  // call (batch-norm statistics over all of them). rotations: none, or one 3 by 3 matrix
  // per shape applied to its points (augmentation; distances, hence neighbour lists, are
  // unchanged). If grads is given, d(mean loss)/d(params) is ADDED to it.
  //
  // After the network, the work is spread over the cores twice: each shape's spectral
  // coefficients (and, backward, its rows of dL/dF) on a thread of their own, then each
  // pair's functional-map solve and loss. Sums run in a fixed order, so this part gives
  // the same bits on any number of threads. Everything after the network (coefficients,
  // solve, loss and their gradients) is computed in double whatever Scalar is, the same
  // arithmetic as coefficients() and fmap() below.
  //
  // Data-parallel (dp given): this process runs only the shapes it owns through the network;
  // batch norm's statistics are summed over the processes (unless sync_batch_norm is false:
  // then each process normalizes its own shapes by their statistics, a different function of
  // the weights, and the results below hold for that function), so are the spectral
  // coefficients (each shape's from its owner). Each process then solves the pairs it owns, or every pair
  // when pairs_owned is empty; the owned pairs' losses and coefficient gradients are summed
  // in one slot per pair (each from its owner, the others' zero: an exact sum), so the loss,
  // and the gradient, are those of every process solving every pair, bit for bit. The loss
  // is the same everywhere. The gradient ADDED to grads is this process's share: summed over
  // the processes it is the gradient of the whole batch.
  struct DataParallel {
    std::vector<char> owned;        // one per shape of the batch
    std::vector<char> pairs_owned;  // one per pair, or empty (every process solves every pair)
    AcrossProcesses sum;            // in-place sum over the processes
    bool sync_batch_norm = true;    // batch norm over the whole batch (false: over this process's shapes)
  };
  // Wall time of the phases of the last loss call, in seconds. Over several processes the
  // batch-norm sums are inside forward and backward and the coefficients' sum inside
  // coefficients and the pairs' results inside pairs, waits for the other processes
  // included.
  struct Phases {
    double forward = 0;       // the stacked batch through the network
    double coefficients = 0;  // spectral projections (and their sum over the processes)
    double pairs = 0;         // the pairs' layer solves, losses and layer backwards (and their sum)
    double backward = 0;      // projections' and network's backward
  };
  const Phases& last_phases() const { return phases_; }
  double loss(const std::vector<const PreparedShape*>& shapes, const std::vector<Pair>& pairs, const Scalar* params,
              Scalar* grads = nullptr, const std::vector<Eigen::Matrix3d>* rotations = nullptr,
              const DataParallel* dp = nullptr);

  // Learned features of one shape (its own network call): n by out_features.
  Matrix<Scalar> features(const PreparedShape& shape, const Scalar* params) {
    return net_.forward(shape.pyramid, input_features<Scalar>(shape.pyramid.levels[0].points), params);
  }

  // Spectral coefficients of one shape's learned features, A = (M Phi)_sub^T F (k by
  // out_features), summed in double as gfm-match does.
  Eigen::MatrixXd coefficients(const PreparedShape& shape, const Scalar* params) {
    return shape.sub.MPhi_sub.transpose() * features(shape, params).template cast<double>();
  }

  // The functional map C (k by k, target by source: C A ~ B) of a test pair, each shape
  // through the network on its own and the layer solved in double: the map gfm-match uses.
  Eigen::MatrixXd fmap(const PreparedShape& source, const PreparedShape& target, const Scalar* params);

  // Batch norm at matching time (docs/method.md). estimate_population runs each shape
  // through the network on its own call, as matching does, and keeps every batch norm's
  // mean and variance over all their points; use_population(true) then normalizes
  // with those instead of each call's (inference only: loss() refuses it).
  void estimate_population(const std::vector<const PreparedShape*>& shapes, const Scalar* params);
  bool has_population() const { return !population_.empty(); }
  void use_population(bool on);
  const std::vector<Eigen::MatrixXd>& population() const { return population_; }  // 2 by C each

  // A model file holding the configuration, the weights, every KPConv's kernel points and,
  // when estimated, the batch norms' population statistics ("NAME/population", 2 by C).
  ModelFile to_model_file(const Scalar* params) const;

  // Loads a model file's weights into params (resized), its kernel points into the network
  // and its population statistics, if it has them (a file from before them has none); the
  // file's configuration must be the one this model was built with (use
  // config_from_json(file.config_json) to build it). Throws InputError naming the file.
  void load_model_file(const ModelFile& m, std::vector<Scalar>& params);

 private:
  // Each batch norm's name in the layout ("enc1/resnetb/unary1/bn"), in batch_norms() order.
  std::vector<std::string> batch_norm_names() const;

  // The layer with the orientation term for one pair: the operators of the chosen feature
  // columns from their coefficients (SpectralOrientation), the oriented solve, and the
  // adjoint carried back to the coefficients.
  class OrientedLayer {
   public:
    OrientedLayer(const GeomFmapsConfig& config, const PreparedShape& source, const PreparedShape& target,
                  const Eigen::MatrixXd& A, const Eigen::MatrixXd& B)
        : source_(source),
          target_(target),
          cols_(orientation_columns(static_cast<int>(A.cols()), config.orient_features)) {
      std::vector<Eigen::MatrixXd> P, Q;
      for (int c : cols_) {
        P.push_back(source.orientation.of(A.col(c)));
        Q.push_back(target.orientation.of(B.col(c)));
      }
      layer_.lambda = config.lambda;
      layer_.weight = config.orient;
      layer_.forward(A, B, source.evals, target.evals, P, Q);
    }
    const Eigen::MatrixXd& C() const { return layer_.C(); }
    void backward(const Eigen::MatrixXd& dC, Eigen::MatrixXd& dA, Eigen::MatrixXd& dB) const {
      std::vector<Eigen::MatrixXd> dP, dQ;
      layer_.backward(dC, dA, dB, dP, dQ);
      for (size_t f = 0; f < cols_.size(); ++f) {
        dA.col(cols_[f]) += source_.orientation.backward(dP[f]);
        dB.col(cols_[f]) += target_.orientation.backward(dQ[f]);
      }
    }

   private:
    const PreparedShape& source_;
    const PreparedShape& target_;
    std::vector<int> cols_;
    OrientedFmap layer_;
  };

  // Every shape's coefficients on every process: each owner's, the others' zero, summed
  // (a sum with zeros is exact).
  static void share_coefficients(std::vector<Eigen::MatrixXd>& coef, const DataParallel& dp);
  // Every pair's loss and, when dA is not empty, its coefficient gradients on every process:
  // each owner's, the others' zero, summed in one slot per pair (exact). The gradients' sizes
  // are the pair's coefficients' (known everywhere after share_coefficients).
  static void share_pair_results(std::vector<double>& losses, std::vector<Eigen::MatrixXd>& dA,
                                 std::vector<Eigen::MatrixXd>& dB, const std::vector<Pair>& pairs,
                                 const std::vector<Eigen::MatrixXd>& coef, const DataParallel& dp);

  static void rotate(Pyramid& pyr, const std::vector<Eigen::Matrix3d>& rotations);

  GeomFmapsConfig config_;
  ParamLayout layout_;
  KPFCNN<Scalar> net_;
  std::vector<Eigen::MatrixXd> population_;  // per batch norm (batch_norms() order), or none
  bool using_population_ = false;
  Pyramid batch_;  // the stacked pyramid of the last loss call (the network points into it)
  Phases phases_;  // of the last loss call
};

// The members below are compiled for float and double once, in src/nn/geomfmaps.cpp; every
// other file links to that copy (explicit instantiation) instead of compiling its own.
template <typename Scalar>
double GeomFmaps<Scalar>::loss(const std::vector<const PreparedShape*>& shapes, const std::vector<Pair>& pairs,
                               const Scalar* params, Scalar* grads, const std::vector<Eigen::Matrix3d>* rotations,
                               const DataParallel* dp) {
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
  for (const PreparedShape* s : shapes)
    if (s->pyramid.levels.empty() || s->sub.MPhi_sub.rows() != s->pyramid.levels[0].size())
      throw InputError("GeomFmaps::loss: a shape's projection does not match its subsampled points");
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
  std::vector<const Pyramid*> parts;
  std::vector<Eigen::Matrix3d> my_rotations;
  for (int s : mine) {
    parts.push_back(&shapes[static_cast<size_t>(s)]->pyramid);
    if (rotations) my_rotations.push_back((*rotations)[static_cast<size_t>(s)]);
  }
  phases_ = Phases();
  Stopwatch watch;
  batch_ = stack_pyramids(parts);
  if (rotations) rotate(batch_, my_rotations);
  struct AcrossGuard {  // batch norm back to per-call statistics, whatever happens
    KPFCNN<Scalar>& net;
    ~AcrossGuard() { net.set_across(nullptr); }
  } guard{net_};
  net_.set_across(dp && dp->sync_batch_norm ? &dp->sum : nullptr);
  const Matrix<Scalar> x0 = input_features<Scalar>(batch_.levels[0].points);
  const Matrix<Scalar>& F = net_.forward(batch_, x0, params);
  GFM_ASSERT(F.rows() == batch_.levels[0].size(), "GeomFmaps::loss: the network returned the wrong number of rows");
  phases_.forward = watch.lap();

  // Spectral coefficients of every shape's features: A_s = (M_s Phi_s)_sub^T F_s (k by d).
  std::vector<SpectralProjection<Scalar>> proj(shapes.size());
  std::vector<Eigen::MatrixXd> coef(shapes.size());  // double from here on (spectral.h)
#pragma omp parallel for schedule(dynamic, 1)
  for (int m = 0; m < num_mine; ++m) {
    const size_t su = static_cast<size_t>(mine[static_cast<size_t>(m)]);
    proj[su].forward(coef[su], F, batch_.levels[0].offsets[static_cast<size_t>(m)], shapes[su]->sub.MPhi_sub);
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
    net_.backward(nullptr, dF, params, grads);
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
  for (const BatchNorm<Scalar>* bn : net_.batch_norms()) {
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
  std::vector<BatchNorm<Scalar>*> bns = net_.batch_norms();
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
  std::vector<BatchNorm<Scalar>*> bns = net_.batch_norms();
  GFM_ASSERT(!on || population_.size() == bns.size(), "GeomFmaps::use_population: no population statistics");
  for (size_t i = 0; i < bns.size(); ++i) bns[i]->fixed = on ? &population_[i] : nullptr;
  using_population_ = on;
}

template <typename Scalar>
ModelFile GeomFmaps<Scalar>::to_model_file(const Scalar* params) const {
  ModelFile m = make_model_file(layout_, params, config_to_json(config_));
  const auto convs = net_.convolutions();
  const auto& names = net_.convolution_names();
  for (size_t i = 0; i < convs.size(); ++i)
    m.constants[names[i] + "/kernel_points"] = convs[i]->kernel / (kKernelRadiusFactor * convs[i]->sigma);
  if (!population_.empty()) {
    const std::vector<std::string> bn_names = batch_norm_names();
    for (size_t i = 0; i < bn_names.size(); ++i) m.constants[bn_names[i] + "/population"] = population_[i];
  }
  return m;
}

template <typename Scalar>
void GeomFmaps<Scalar>::load_model_file(const ModelFile& m, std::vector<Scalar>& params) {
  params.resize(layout_.size());
  copy_weights(m, layout_, params.data());
  auto convs = net_.convolutions();
  const auto& names = net_.convolution_names();
  for (size_t i = 0; i < convs.size(); ++i) {
    const auto it = m.constants.find(names[i] + "/kernel_points");
    if (it == m.constants.end()) throw InputError(m.path + ": model file has no kernel points for " + names[i]);
    if (it->second.rows() != convs[i]->K || it->second.cols() != 3)
      throw InputError(m.path + ": kernel points of " + names[i] + " have the wrong shape");
    convs[i]->set_kernel(it->second, convs[i]->sigma);
  }
  // Population statistics: all of them or none.
  use_population(false);
  population_.clear();
  const std::vector<std::string> bn_names = batch_norm_names();
  const std::vector<BatchNorm<Scalar>*> bns = net_.batch_norms();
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

template <typename Scalar>
void GeomFmaps<Scalar>::rotate(Pyramid& pyr, const std::vector<Eigen::Matrix3d>& rotations) {
  for (auto& level : pyr.levels) {
    for (size_t s = 0; s < rotations.size(); ++s) {
      auto block = level.points.middleRows(level.offsets[s], level.lengths[s]);
      block = (block * rotations[s].transpose()).eval();
    }
  }
}

extern template class GeomFmaps<float>;
extern template class GeomFmaps<double>;

}  // namespace gfm::nn
