// The network's loops, compiled for the two scalar types the toolkit uses: float (training
// and matching) and double (gradient tests). include/gfm/nn/kpfcnn.h states the architecture.
#include "gfm/nn/kpfcnn.h"

#include <string>
#include <utility>
#include <vector>

#include "gfm/util/error.h"

namespace gfm::nn {

namespace {

// The geometry of a convolution within level l, and of a strided one from level l to l+1.
ConvGeometry same_level(const Pyramid& pyr, int l) {
  const auto& lv = pyr.levels[static_cast<size_t>(l)];
  ConvGeometry g;
  g.queries = &lv.points;
  g.support = &lv.points;
  g.neighbors = &lv.conv;
  return g;
}

ConvGeometry strided(const Pyramid& pyr, int l) {  // level l+1 queries in level l
  ConvGeometry g;
  g.queries = &pyr.levels[static_cast<size_t>(l + 1)].points;
  g.support = &pyr.levels[static_cast<size_t>(l)].points;
  g.neighbors = &pyr.levels[static_cast<size_t>(l)].pool;
  return g;
}

}  // namespace

template <typename Scalar>
KPFCNN<Scalar>::KPFCNN(const NetworkConfig& config, ParamLayout& layout) : config_(config) {
  const int L = config.levels();
  if (L < 1) throw InputError("KPFCNN: at least one level is needed");
  for (int w : config.widths)
    if (w < 8 || w % 4 != 0) throw InputError("KPFCNN: widths must be multiples of 4, at least 8");
  if (config.out_features < 1 || config.in_features < 1)
    throw InputError("KPFCNN: in_features and out_features must be positive");
  const int K = config.kernel_size;
  for (int l = 0; l < L; ++l) {
    enc_names_.push_back("enc" + std::to_string(l));
    dec_names_.push_back("dec" + std::to_string(l));
  }
  simple_.declare(layout, "enc0/simple", K, config.in_features, config.widths[0] / 2);
  set_kernel(simple_.conv, 0, "enc0/simple/kpconv");
  enc_.resize(static_cast<size_t>(2 * L - 1));
  int in = config.widths[0] / 2;
  for (int l = 0; l < L; ++l) {
    if (l > 0) {
      auto& s = enc_[static_cast<size_t>(2 * l - 1)];
      s.declare(layout, "enc" + std::to_string(l) + "/strided", K, in, in, true);
      set_kernel(s.conv, l - 1, "enc" + std::to_string(l) + "/strided/kpconv");
    }
    auto& r = enc_[static_cast<size_t>(2 * l)];
    r.declare(layout, "enc" + std::to_string(l) + "/resnetb", K, in, config.widths[static_cast<size_t>(l)], false);
    set_kernel(r.conv, l, "enc" + std::to_string(l) + "/resnetb/kpconv");
    in = config.widths[static_cast<size_t>(l)];
  }
  dec_.resize(static_cast<size_t>(L - 1));
  up_.resize(static_cast<size_t>(L - 1));
  cat_.resize(static_cast<size_t>(L - 1));
  for (int l = L - 2; l >= 0; --l) {
    const int skip = config.widths[static_cast<size_t>(l)];
    const int out = l == 0 ? config.out_features : skip;
    dec_[static_cast<size_t>(l)].declare(layout, "dec" + std::to_string(l) + "/unary", in + skip, out, true);
    in = out;
  }
  out_channels_ = in;
  if (L == 1) {  // no decoder: a final unary maps w_0 to out_features
    dec_.resize(1);
    dec_[0].declare(layout, "dec0/unary", in, config.out_features, true);
    out_channels_ = config.out_features;
  }
}

template <typename Scalar>
const Matrix<Scalar>& KPFCNN<Scalar>::forward(const Pyramid& pyr, const Matrix<Scalar>& x0, const Scalar* params) {
  const int L = config_.levels();
  if (pyr.num_levels() != L) throw InputError("KPFCNN: the pyramid has the wrong number of levels");
  if (x0.rows() != pyr.levels[0].size() || x0.cols() != config_.in_features)
    throw InputError("KPFCNN: input features do not match the level-0 points");
  skips_.assign(static_cast<size_t>(L), nullptr);
  const Matrix<Scalar>* x = &simple_.forward(x0, same_level(pyr, 0), params);
  for (int l = 0; l < L; ++l) {
    if (l > 0) x = &enc_[static_cast<size_t>(2 * l - 1)].forward(*x, strided(pyr, l - 1), params);
    x = &enc_[static_cast<size_t>(2 * l)].forward(*x, same_level(pyr, l), params);
    skips_[static_cast<size_t>(l)] = x;
  }
  if (L == 1) return dec_[0].forward(*x, params);
  for (int l = L - 2; l >= 0; --l) {
    auto& up = up_[static_cast<size_t>(l)];
    const detail::ProbedPass pass(probe_, dec_names_[static_cast<size_t>(l)], false);
    pass("upsample", "upsample+concat", [&] {
      up.up.forward(up.out, *x, pyr.levels[static_cast<size_t>(l)].upsample);
      concat_forward(cat_[static_cast<size_t>(l)], up.out, *skips_[static_cast<size_t>(l)]);
    });
    x = &dec_[static_cast<size_t>(l)].forward(cat_[static_cast<size_t>(l)], params);
  }
  return *x;
}

template <typename Scalar>
void KPFCNN<Scalar>::backward(Matrix<Scalar>* dx0, const Matrix<Scalar>& dout, const Scalar* params,
                              Scalar* grads) const {
  const int L = config_.levels();
  std::vector<Matrix<Scalar>> dskip(static_cast<size_t>(L));  // d/d encoder output of each level
  if (L == 1) {
    dec_[0].backward(&dskip[0], dout, params, grads);
  } else {
    Matrix<Scalar> dcur = dout;
    for (int l = 0; l <= L - 2; ++l) {
      Matrix<Scalar> dcat, dup, dcoarse;
      dec_[static_cast<size_t>(l)].backward(&dcat, dcur, params, grads);
      const detail::ProbedPass pass(probe_, dec_names_[static_cast<size_t>(l)], true);
      pass("upsample", "upsample+concat", [&] {
        concat_backward(&dup, &dskip[static_cast<size_t>(l)], dcat, up_[static_cast<size_t>(l)].out.cols());
        up_[static_cast<size_t>(l)].up.backward(&dcoarse, dup);
      });
      // The upsample of level l read the bottleneck (l = L-2) or dec_[l+1]'s output.
      if (l == L - 2) {
        dskip[static_cast<size_t>(L - 1)] = std::move(dcoarse);
      } else {
        dcur = std::move(dcoarse);
      }
    }
  }
  // Encoder, from the coarsest level back; each level's output gradient is its skip
  // gradient plus what flows back from the next level's strided block.
  Matrix<Scalar> dnext;  // d/d level-l output coming from level l+1's strided block
  for (int l = L - 1; l >= 0; --l) {
    Matrix<Scalar> dlevel = std::move(dskip[static_cast<size_t>(l)]);
    if (dnext.size()) {
      const detail::ProbedPass pass(probe_, enc_names_[static_cast<size_t>(l)], true);
      pass("skip_add", "add", [&] { dlevel += dnext; });
    }
    Matrix<Scalar> din;
    enc_[static_cast<size_t>(2 * l)].backward(&din, dlevel, params, grads);
    if (l > 0) {
      dnext.resize(0, 0);
      enc_[static_cast<size_t>(2 * l - 1)].backward(&dnext, din, params, grads);
    } else {
      simple_.backward(dx0, din, params, grads);
    }
  }
}

template <typename Scalar>
void KPFCNN<Scalar>::set_probe(LayerProbe* probe) {
  probe_ = probe;
  simple_.probe = probe;
  for (auto& b : enc_) b.set_probe(probe);
  for (auto& d : dec_) d.probe = probe;
}

template <typename Scalar>
void KPFCNN<Scalar>::set_kernel(KPConv<Scalar>& conv, int support_level, const std::string& name) {
  conv_names_.push_back(name);
  const double sigma = config_.dl * static_cast<double>(1 << support_level);
  conv.set_kernel(kernel_points(config_.kernel_size, config_.kernel_seed + kernel_count_++), sigma);
}

template class KPFCNN<float>;
template class KPFCNN<double>;

}  // namespace gfm::nn
