// Matching with a trained model (gfm-train's model.gfm): learned features -> regularized
// functional-map layer -> point map -> optional ZoomOut (method.md, "Matching and
// refinement").
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "gfm/match/options.h"
#include "gfm/spectral/shape.h"

namespace gfm {

namespace nn {
struct GeomFmapsConfig;
}

// Batch norm's statistics at matching time (gfm-match --batch-norm).
enum class BatchNormStatistics {
  Shape,       // "shape": each shape's own
  Population,  // "population": the training population's, stored in the model
};
template <>
struct EnumNames<BatchNormStatistics> {
  static constexpr const char* what = "batch-norm statistics";
  static constexpr EnumName<BatchNormStatistics> values[] = {{BatchNormStatistics::Shape, "shape"},
                                                             {BatchNormStatistics::Population, "population"}};
};

// Where the learned pipeline's first point map comes from (gfm-match --extract; method.md,
// "The point map from the features").
enum class Extraction {
  Fmap,      // "fmap": the layer's functional map C21, then its point map or ZoomOut from it
  Features,  // "features": each source vertex's nearest target vertex in feature space
             // (pointmap_from_features), then that map itself or ZoomOut from its functional map
};
template <>
struct EnumNames<Extraction> {
  static constexpr const char* what = "extraction";
  static constexpr EnumName<Extraction> values[] = {{Extraction::Fmap, "fmap"}, {Extraction::Features, "features"}};
};

// Test-time adaptation (gfm-match --adapt; docs/method.md, "Adapting to the pair"): Adam
// steps on the unsupervised loss of one pair alone (nn::LossWeights::unsupervised(), both
// directions), from the model's weights.
struct AdaptOptions {
  int steps = 0;           // 0: no adaptation
  double lr = 1e-4;        // constant learning rate
  std::uint64_t seed = 1;  // of the dropout masks (DiffusionNet)
};

struct AdaptReport {
  double loss_before = 0, loss_after = 0;  // the pair's unsupervised loss, without dropout
};

class LearnedModel {
 public:
  // Reads a model file; throws InputError naming the file when it is missing, damaged or
  // not a GeomFmaps model.
  explicit LearnedModel(const std::string& path);
  ~LearnedModel();
  LearnedModel(LearnedModel&&) noexcept;
  LearnedModel& operator=(LearnedModel&&) noexcept;

  const nn::GeomFmapsConfig& config() const;
  int k() const;  // size of the layer's functional map

  // Batch norm's statistics at matching time: each shape's own (the default, as in training's
  // forward calls and the authors' code) or the population's that gfm-train stored in the
  // model (over its training shapes, each on its own). use_population(true) throws
  // InputError naming the file when the model has none (a model from before them).
  bool has_population() const;
  void use_population(bool on);
  void use_statistics(BatchNormStatistics s) { use_population(s == BatchNormStatistics::Population); }

  // Spectral coefficients of a shape's learned features, A = (M Phi)_sub^T F (k by d). The
  // shape goes through the network on its own (batch-norm statistics of that shape, or the
  // population's). Needs a basis of at least k() eigenpairs. Not thread-safe (the network
  // keeps its activations).
  Eigen::MatrixXd coefficients(const Shape& shape) const;

  // The shape's learned features at its vertices (#V by d): the network's output at the
  // point each vertex belongs to (KPConv: its grid cell; DiffusionNet: itself). Same
  // statistics and threading as coefficients().
  Eigen::MatrixXd vertex_features(const Shape& shape) const;

  // A copy of this model whose weights took o.steps Adam steps on the unsupervised loss of
  // the pair (source, target) alone, from this model's weights (which, like the file, stay as
  // they are). The copy matches with the same batch-norm statistics as this model, but batch
  // norm runs on the two shapes' statistics during the steps. Deterministic for its arguments
  // and the thread count. report, when given, receives the pair's unsupervised loss before and
  // after the steps (without dropout). Throws InputError when o.steps < 0 or o.lr <= 0. Not
  // thread-safe.
  LearnedModel adapted(const Shape& source, const Shape& target, const AdaptOptions& o,
                       AdaptReport* report = nullptr) const;

  // C21 (k by k): target coefficients -> source coefficients, the map whose point map is T12
  // (pointmap.h), from the regularized layer on the two shapes' coefficients.
  Eigen::MatrixXd fmap21(const Shape& source, const Eigen::MatrixXd& A1, const Shape& target,
                         const Eigen::MatrixXd& A2) const;

 private:
  struct Impl;
  LearnedModel() = default;
  std::unique_ptr<Impl> impl_;
};

// Like match_shapes, with the learned map in place of the descriptor map: C21_init from the
// model, then ZoomOut (options.zoomout, options.schedule) or the point map of C21_init.
// options.k, descriptors and lambda are not used (the model fixes them).
// A1, A2: coefficients(source), coefficients(target), computed once per shape in batch use.
MatchResult match_shapes_with_model(const Shape& source, const Shape& target, const LearnedModel& model,
                                    const MatchOptions& options, const ProgressFn& progress = nullptr);
MatchResult match_shapes_with_model(const Shape& source, const Eigen::MatrixXd& A1, const Shape& target,
                                    const Eigen::MatrixXd& A2, const LearnedModel& model, const MatchOptions& options,
                                    const ProgressFn& progress = nullptr);

// The point map from the features (Extraction::Features): T12 = pointmap_from_features(F1,
// F2), then with options.zoomout ZoomOut from its functional map C21_init at the schedule's
// k0, else T12 itself with C21 = C21_init its functional map at the model's k. The layer is
// not solved. F1, F2: vertex_features(source), vertex_features(target).
MatchResult match_shapes_by_features(const Shape& source, const Shape& target, const LearnedModel& model,
                                     const MatchOptions& options, const ProgressFn& progress = nullptr);
MatchResult match_shapes_by_features(const Shape& source, const Eigen::MatrixXd& F1, const Shape& target,
                                     const Eigen::MatrixXd& F2, const LearnedModel& model, const MatchOptions& options,
                                     const ProgressFn& progress = nullptr);

}  // namespace gfm
