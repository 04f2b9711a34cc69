// The two backbones of GeomFmaps (nn/backbone.h): KPConv on the point pyramid, DiffusionNet on
// the mesh's vertices.
#include "gfm/nn/backbone.h"

#include <string>
#include <utility>

#include "gfm/nn/diffusion_net.h"
#include "gfm/util/error.h"

namespace gfm::nn {

namespace {

template <typename Scalar>
class KPConvBackbone final : public Backbone<Scalar> {
 public:
  KPConvBackbone(const GeomFmapsConfig& config, ParamLayout& layout) : net_(config.network, layout) {}

  void check(const PreparedShape& s) const override {
    if (s.pyramid.levels.empty() || s.sub.MPhi_sub.rows() != s.pyramid.levels[0].size())
      throw InputError("GeomFmaps: shape " + s.name + " was not prepared for the KPConv backbone");
  }

  const Matrix<Scalar>& forward(const std::vector<const PreparedShape*>& shapes, const BatchDraw& draw,
                                const Scalar* params) override {
    const Pyramid* input = &shapes[0]->pyramid;
    if (shapes.size() > 1 || draw.rotations) {  // one shape as it is runs on its own pyramid
      std::vector<const Pyramid*> parts;
      for (const PreparedShape* s : shapes) parts.push_back(&s->pyramid);
      batch_ = stack_pyramids(parts);
      if (draw.rotations) rotate(batch_, *draw.rotations);
      input = &batch_;
    }
    offsets_.assign(input->levels[0].offsets.begin(), input->levels[0].offsets.end());
    const Matrix<Scalar>& F = net_.forward(*input, input_features<Scalar>(input->levels[0].points), params);
    GFM_ASSERT(F.rows() == input->levels[0].size(), "KPConv backbone: the network returned the wrong number of rows");
    return F;
  }

  const std::vector<Eigen::Index>& offsets() const override { return offsets_; }

  void backward(const Matrix<Scalar>& dF, const Scalar* params, Scalar* grads) override {
    net_.backward(nullptr, dF, params, grads);
  }

  std::vector<BatchNorm<Scalar>*> batch_norms() override { return net_.batch_norms(); }

  void write_constants(ModelFile& m) const override {
    const auto convs = net_.convolutions();
    const auto& names = net_.convolution_names();
    for (size_t i = 0; i < convs.size(); ++i)
      m.constants[names[i] + "/kernel_points"] = convs[i]->kernel / (kKernelRadiusFactor * convs[i]->sigma);
  }

  void read_constants(const ModelFile& m) override {
    auto convs = net_.convolutions();
    const auto& names = net_.convolution_names();
    for (size_t i = 0; i < convs.size(); ++i) {
      const auto it = m.constants.find(names[i] + "/kernel_points");
      if (it == m.constants.end()) throw InputError(m.path + ": model file has no kernel points for " + names[i]);
      if (it->second.rows() != convs[i]->K || it->second.cols() != 3)
        throw InputError(m.path + ": kernel points of " + names[i] + " have the wrong shape");
      convs[i]->set_kernel(it->second, convs[i]->sigma);
    }
  }

  KPFCNN<Scalar>* kpfcnn() override { return &net_; }

 private:
  // Each shape's points (all levels) turned by its rotation; distances, hence neighbour lists,
  // are unchanged.
  static void rotate(Pyramid& pyr, const std::vector<Eigen::Matrix3d>& rotations) {
    for (auto& level : pyr.levels)
      for (size_t s = 0; s < rotations.size(); ++s) {
        auto block = level.points.middleRows(level.offsets[s], level.lengths[s]);
        block = (block * rotations[s].transpose()).eval();
      }
  }

  KPFCNN<Scalar> net_;
  Pyramid batch_;  // the stacked pyramid of the last forward (the network points into it)
  std::vector<Eigen::Index> offsets_;
};

DiffusionNetConfig network_config(const GeomFmapsConfig& c) {
  DiffusionNetConfig d;
  d.in_features = c.diffusion.in_channels();
  d.width = c.diffusion.width;
  d.blocks = c.diffusion.blocks;
  d.out_features = c.network.out_features;
  d.dropout = c.diffusion.dropout;
  return d;
}

template <typename Scalar>
class DiffusionNetBackbone final : public Backbone<Scalar> {
 public:
  DiffusionNetBackbone(const GeomFmapsConfig& config, ParamLayout& layout)
      : config_(config), net_(network_config(config), layout) {}

  void check(const PreparedShape& s) const override {
    const SurfaceInputs<Scalar>* in = s.surface<Scalar>();
    if (!in)
      throw InputError("GeomFmaps: shape " + s.name + " was not prepared for the DiffusionNet backbone (in this " +
                       "precision)");
    if (in->operators.rows() != s.sub.MPhi_sub.rows() || in->features.rows() != s.sub.MPhi_sub.rows() ||
        in->features.cols() != config_.diffusion.in_channels() || in->input != config_.diffusion.input ||
        in->operators.basis.k() != config_.diffusion.eigs)
      throw InputError("GeomFmaps: shape " + s.name + " was prepared for another DiffusionNet configuration");
  }

  const Matrix<Scalar>& forward(const std::vector<const PreparedShape*>& shapes, const BatchDraw& draw,
                                const Scalar* params) override {
    std::vector<const SurfaceOperators<Scalar>*> parts;
    offsets_.clear();
    Eigen::Index rows = 0;
    for (const PreparedShape* s : shapes) {
      parts.push_back(&s->surface<Scalar>()->operators);
      offsets_.push_back(rows);
      rows += s->surface<Scalar>()->features.rows();
    }
    ops_ = stack(parts);
    x0_.resize(rows, config_.diffusion.in_channels());
    for (size_t i = 0; i < shapes.size(); ++i) {
      const Matrix<Scalar>& x = shapes[i]->surface<Scalar>()->features;
      auto block = x0_.middleRows(offsets_[i], x.rows());
      if (draw.rotations && config_.diffusion.input == InputType::Xyz)  // intrinsic inputs do not turn
        block = x * (*draw.rotations)[i].transpose().cast<Scalar>();
      else
        block = x;
    }
    return net_.forward(x0_, ops_, params, DropoutDraw{draw.training, draw.seed, draw.keys});
  }

  const std::vector<Eigen::Index>& offsets() const override { return offsets_; }

  void backward(const Matrix<Scalar>& dF, const Scalar* params, Scalar* grads) override {
    net_.backward(nullptr, dF, params, grads);
  }

  std::vector<BatchNorm<Scalar>*> batch_norms() override { return {}; }
  void write_constants(ModelFile&) const override {}
  void read_constants(const ModelFile&) override {}

 private:
  GeomFmapsConfig config_;
  DiffusionNet<Scalar> net_;
  BatchOperators<Scalar> ops_;  // of the last forward
  Matrix<Scalar> x0_;
  std::vector<Eigen::Index> offsets_;
};

}  // namespace

template <typename Scalar>
std::unique_ptr<Backbone<Scalar>> make_backbone(const GeomFmapsConfig& config, ParamLayout& layout) {
  if (config.kpconv()) return std::make_unique<KPConvBackbone<Scalar>>(config, layout);
  return std::make_unique<DiffusionNetBackbone<Scalar>>(config, layout);
}

template std::unique_ptr<Backbone<float>> make_backbone(const GeomFmapsConfig&, ParamLayout&);
template std::unique_ptr<Backbone<double>> make_backbone(const GeomFmapsConfig&, ParamLayout&);

}  // namespace gfm::nn
