// The whole learned model of the paper: backbone features (KPConv or DiffusionNet,
// nn/backbone.h) -> projection on the bases -> regularized functional-map layer -> spectral
// loss, with the gradient of that loss for every weight (method.md). One call gives the loss
// of a batch of pairs, with or without its gradient; another gives the functional map of a
// test pair.
//
// A shape enters as a PreparedShape (nn/prepared_shape.h), made once per shape for the
// model's configuration.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <memory>
#include <optional>

#include "gfm/fmaps/fmap.h"
#include "gfm/fmaps/orientation.h"
#include "gfm/nn/backbone.h"
#include "gfm/nn/kpfcnn.h"
#include "gfm/nn/model_config.h"
#include "gfm/nn/model_file.h"
#include "gfm/nn/params.h"
#include "gfm/nn/prepared_shape.h"
#include "gfm/nn/spectral.h"
#include "gfm/spectral/shape.h"
#include "gfm/util/error.h"
#include "gfm/util/stopwatch.h"

namespace gfm::nn {

// The terms of the training loss of a pair (a, b) and their weights (docs/method.md,
// "Training without ground truth"). C_ab is the layer's map from a's coefficients to b's, C_ba
// the reverse map, solved only when a term other than the supervised one is on:
//   supervised     ||C_ab - C_gt||^2 (the paper's loss; needs the pair's C_gt)
//   bijectivity    ||C_ab C_ba - I||^2 + ||C_ba C_ab - I||^2
//   orthogonality  ||C_ab^T C_ab - I||^2 + ||C_ba^T C_ba - I||^2
//   laplacian      ||C_ab L_a - L_b C_ab||^2 + ||C_ba L_b - L_a C_ba||^2 (L: the eigenvalues)
//   coupling       ||C_ab - Phi_b^+ Pi_ba Phi_a||^2 + ||C_ba - Phi_a^+ Pi_ab Phi_b||^2, Pi_ba the
//                  soft point map of the features at coupling_samples farthest points of each
//                  shape (rows scaled to unit length) at temperature coupling_temperature
// (fmaps/structural_losses.h). None but the first needs ground truth.
struct LossWeights {
  double supervised = 1;
  double bijectivity = 0;
  double orthogonality = 0;
  double laplacian = 0;
  double coupling = 0;
  double coupling_temperature = 0.07;
  int coupling_samples = 200;  // per shape (all its points when it has fewer)
  // A term that needs both directions of each pair, and no ground truth, is on.
  bool structural() const { return bijectivity > 0 || orthogonality > 0 || laplacian > 0 || coupling > 0; }
  // gfm-train --loss unsupervised: no supervised term; the weights were chosen on a validation
  // family (docs/method.md, "Training without ground truth").
  static LossWeights unsupervised() {
    LossWeights w;
    w.supervised = 0;
    w.bijectivity = 1;
    w.orthogonality = 1;
    w.coupling = 10;
    return w;
  }
  bool operator==(const LossWeights& o) const {
    return supervised == o.supervised && bijectivity == o.bijectivity && orthogonality == o.orthogonality &&
           laplacian == o.laplacian && coupling == o.coupling && coupling_temperature == o.coupling_temperature &&
           coupling_samples == o.coupling_samples;
  }
  bool operator!=(const LossWeights& o) const { return !(*this == o); }
};

// Each term of a loss call, unweighted, as a mean over its pairs.
struct LossParts {
  double supervised = 0, bijectivity = 0, orthogonality = 0, laplacian = 0, coupling = 0;
};

template <typename Scalar>
class GeomFmaps {
 public:
  // A training pair of a batch: indices into the batch's shapes, and C_gt (k by k,
  // target by source, method.md: C_gt = Phi2[vts2]^+ Phi1[vts1]); C_gt may be null when the
  // loss has no supervised term.
  struct Pair {
    int source = 0;
    int target = 0;
    const Eigen::MatrixXd* C_gt = nullptr;
  };

  explicit GeomFmaps(const GeomFmapsConfig& config) : config_(config) {
    if (config.k < 1) throw InputError("GeomFmaps: k must be positive");
    if (config.lambda < 0) throw InputError("GeomFmaps: lambda must be >= 0");
    backbone_ = make_backbone<Scalar>(config, layout_);
  }

  // Not copyable: the network's layers hold pointers into the model (population statistics).
  GeomFmaps(const GeomFmaps&) = delete;
  GeomFmaps& operator=(const GeomFmaps&) = delete;

  const GeomFmapsConfig& config() const { return config_; }
  // The terms of loss() and their weights (the paper's supervised loss by default). Throws
  // InputError for a negative weight or when every weight is zero.
  void set_loss_weights(const LossWeights& w);
  const LossWeights& loss_weights() const { return weights_; }
  // The terms of the last loss call, each unweighted and averaged over the pairs (a term
  // whose weight is zero is not computed and reads 0).
  const LossParts& last_parts() const { return parts_; }
  const ParamLayout& layout() const { return layout_; }
  std::size_t num_params() const { return layout_.size(); }
  Backbone<Scalar>& backbone() { return *backbone_; }
  // The KPConv network of a KPConv model (benches, probes); throws InputError for another backbone.
  KPFCNN<Scalar>& network() {
    if (!backbone_->kpfcnn()) throw InputError("GeomFmaps::network: the model's backbone is not KPConv");
    return *backbone_->kpfcnn();
  }

  // Mean loss over `pairs` (the weighted sum of the terms of loss_weights()). All the batch's shapes go through the
  // network in one call (batch-norm statistics over all of them). rotations: none, or one 3 by 3 matrix per shape
  // applied to its points (augmentation; distances, hence neighbour lists, are unchanged; DiffusionNet's intrinsic
  // inputs do not change). dropout_seed: training's dropout (DiffusionNet) with masks from this seed and each shape's
  // index in the batch; none: no dropout. If grads is given, d(mean loss)/d(params) is ADDED to it.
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
              const DataParallel* dp = nullptr, std::optional<std::uint64_t> dropout_seed = std::nullopt);

  // Learned features of one shape (its own network call): n by out_features.
  Matrix<Scalar> features(const PreparedShape& shape, const Scalar* params) {
    backbone_->check(shape);
    return backbone_->forward({&shape}, BatchDraw(), params);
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
  bool using_population() const { return using_population_; }
  void use_population(bool on);
  const std::vector<Eigen::MatrixXd>& population() const { return population_; }  // 2 by C each

  // A model file holding the configuration, the weights, the backbone's constants (every
  // KPConv's kernel points) and, when estimated, the batch norms' population statistics
  // ("NAME/population", 2 by C). Format version 1 for a KPConv model, 2 for another backbone
  // (which a build from before backbones refuses by its version).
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
                  const Eigen::MatrixXd& A, const Eigen::MatrixXd& B);
    const Eigen::MatrixXd& C() const { return layer_.C(); }
    // dA, dB (sized as A, B) += the adjoint of dC, through the solve and the operators.
    void backward(const Eigen::MatrixXd& dC, Eigen::MatrixXd& dA, Eigen::MatrixXd& dB) const;

   private:
    const PreparedShape& source_;
    const PreparedShape& target_;
    std::vector<int> cols_;
    OrientedFmap layer_;
  };

  // One pair's gradients: coefficients, and with the coupling term the shapes' scaled features
  // at their samples.
  struct PairGrads {
    Eigen::MatrixXd dA, dB, dFa, dFb;
  };
  // A shape's part in the coupling term: its samples (rows of its network output), its basis
  // there and that basis's pseudo-inverse (every process computes these for every shape), and
  // its features there, as they are (F; on the shape's owner only) and scaled (F_unit).
  struct CouplingShape {
    Eigen::VectorXi rows;
    Eigen::MatrixXd Phi, Phi_pinv, F, F_unit;
  };
  CouplingShape coupling_samples(const PreparedShape& s) const;
  void coupling_features(CouplingShape& c, const Matrix<Scalar>& F, Eigen::Index offset) const;
  // Every shape's coefficients on every process: each owner's, the others' zero, summed
  // (a sum with zeros is exact).
  static void share_coefficients(std::vector<Eigen::MatrixXd>& coef, const DataParallel& dp);
  // Every shape's scaled sampled features (F_unit) on every process, the same way.
  static void share_coupling_features(std::vector<CouplingShape>& coupling, Eigen::Index width, const DataParallel& dp);
  // Every pair's loss, its parts and, when dA is not empty, its gradients on every process:
  // each owner's, the others' zero, summed in one slot per pair (exact). The gradients' sizes
  // are the pair's coefficients' (known everywhere after share_coefficients) and, with the
  // coupling term (coupling not empty), its shapes' sampled features'.
  static void share_pair_results(std::vector<double>& losses, std::vector<LossParts>& parts,
                                 std::vector<PairGrads>& grads, const std::vector<Pair>& pairs,
                                 const std::vector<Eigen::MatrixXd>& coef, const std::vector<CouplingShape>& coupling,
                                 const DataParallel& dp);

  // The layer of one direction of a pair: OrientedLayer with the orientation term, the
  // per-row solve without it.
  class PairLayer {
   public:
    PairLayer(const GeomFmapsConfig& config, const PreparedShape& source, const PreparedShape& target,
              const Eigen::MatrixXd& A, const Eigen::MatrixXd& B);
    const Eigen::MatrixXd& C() const { return oriented_ ? oriented_->C() : plain_.C; }
    void backward(const Eigen::MatrixXd& dC, Eigen::MatrixXd& dA, Eigen::MatrixXd& dB) const;

   private:
    std::optional<OrientedLayer> oriented_;
    RegularizedFmap<double> plain_;
  };

  // One pair's loss (weighted sum of its terms, each term's value into parts) and, when g is
  // given, the gradients of `scale` times it ADDED to g.
  double pair_loss(const Pair& p, const PreparedShape& source, const PreparedShape& target, const Eigen::MatrixXd& A,
                   const Eigen::MatrixXd& B, const CouplingShape* ca, const CouplingShape* cb, double scale,
                   LossParts& parts, PairGrads* g) const;

  GeomFmapsConfig config_;
  LossWeights weights_;
  LossParts parts_;  // of the last loss call
  ParamLayout layout_;
  std::unique_ptr<Backbone<Scalar>> backbone_;
  std::vector<Eigen::MatrixXd> population_;  // per batch norm (batch_norms() order), or none
  bool using_population_ = false;
  Phases phases_;  // of the last loss call
};

// The members above are compiled for float and double once, in src/nn/geomfmaps.cpp; every
// other file links to that copy.
extern template class GeomFmaps<float>;
extern template class GeomFmaps<double>;

}  // namespace gfm::nn
