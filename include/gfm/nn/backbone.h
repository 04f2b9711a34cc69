// The feature extractor of a GeomFmaps model (docs/method.md, "Backbones"): a batch of
// prepared shapes in, learned features at their points out, and the way back. Two are built:
// KPConv's KPFCNN on the grid-subsampled points (the paper's) and DiffusionNet on the mesh's
// vertices. Everything after the features (projection, functional-map layer, loss) is the
// same for both.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "gfm/nn/kpfcnn.h"
#include "gfm/nn/layers.h"
#include "gfm/nn/model_config.h"
#include "gfm/nn/model_file.h"
#include "gfm/nn/params.h"
#include "gfm/nn/prepared_shape.h"

namespace gfm::nn {

// How a forward call treats a batch: each shape's rotation (augmentation; none when null),
// and whether it trains (dropout) with which seed. keys: one per shape of `shapes`, the shape's
// index in the whole batch (a data-parallel process runs a part of it).
struct BatchDraw {
  const std::vector<Eigen::Matrix3d>* rotations = nullptr;
  bool training = false;
  std::uint64_t seed = 0;
  std::vector<std::uint64_t> keys;
};

template <typename Scalar>
class Backbone {
 public:
  virtual ~Backbone() = default;

  // Throws InputError when a shape was not prepared for this backbone (in this precision).
  virtual void check(const PreparedShape& shape) const = 0;
  // The features of `shapes` stacked row after row: shape i's rows, one per point of its
  // sub.points, start at offsets()[i]. Keeps what backward needs (the shapes outlive it).
  virtual const Matrix<Scalar>& forward(const std::vector<const PreparedShape*>& shapes, const BatchDraw& draw,
                                        const Scalar* params) = 0;
  virtual const std::vector<Eigen::Index>& offsets() const = 0;
  // Adds d(loss)/d(params) to grads, given dF = d(loss)/d(features) of the last forward.
  virtual void backward(const Matrix<Scalar>& dF, const Scalar* params, Scalar* grads) = 0;

  // The batch norms, in a fixed order (none for DiffusionNet), and where their statistics are
  // summed over processes (null: each call's own).
  virtual std::vector<BatchNorm<Scalar>*> batch_norms() = 0;
  void set_across(const AcrossProcesses* across) {
    for (BatchNorm<Scalar>* bn : batch_norms()) bn->across = across;
  }
  // The constants a model file keeps beside the weights (KPConv's kernel points), and back;
  // read_constants throws InputError naming the file when one is missing or malformed.
  virtual void write_constants(ModelFile& m) const = 0;
  virtual void read_constants(const ModelFile& m) = 0;
  // The KPConv network itself, or null (for benches and probes).
  virtual KPFCNN<Scalar>* kpfcnn() { return nullptr; }
};

// The backbone config.backbone names, its tensors declared in `layout`.
template <typename Scalar>
std::unique_ptr<Backbone<Scalar>> make_backbone(const GeomFmapsConfig& config, ParamLayout& layout);

extern template std::unique_ptr<Backbone<float>> make_backbone(const GeomFmapsConfig&, ParamLayout&);
extern template std::unique_ptr<Backbone<double>> make_backbone(const GeomFmapsConfig&, ParamLayout&);

}  // namespace gfm::nn
