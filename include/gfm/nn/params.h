// Parameters of a network: one flat buffer carved into named views.
//
// A network declares its tensors once into a ParamLayout (name, rows, cols, how to
// initialise). Values and gradients then live in two flat arrays of layout.size() scalars;
// a layer keeps only a ParamRef (offset and shape) and reads its tensor from the array it
// is handed, so the same layout serves float training, double gradient checks, the
// optimizer (which walks the whole buffer) and the model file (which stores it raw).
//
// Point features everywhere in gfm::nn are row-major N by C matrices (one point's channels
// contiguous), see Matrix below.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstddef>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>
#include "gfm/util/error.h"

namespace gfm::nn {

template <typename Scalar>
using Matrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <typename Scalar>
using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;

// How a tensor is initialised.
//  Zero, One: constants (batch-norm shift and scale).
//  KaimingUniform: uniform in +-sqrt(6 / fan_in) (He et al. 2015, for LeakyReLU nets).
enum class Init { Zero, One, KaimingUniform };

// Where a tensor lives in the flat buffer: a rows by cols row-major block at offset.
struct ParamRef {
  std::size_t offset = 0;
  Eigen::Index rows = 0;
  Eigen::Index cols = 0;
  std::size_t size() const { return static_cast<std::size_t>(rows * cols); }
};

struct ParamSpec {
  std::string name;
  ParamRef ref;
  Init init = Init::Zero;
  Eigen::Index fan_in = 0;
};

class ParamLayout {
 public:
  // Appends a rows by cols tensor. Names must be unique (they key the model file).
  ParamRef add(const std::string& name, Eigen::Index rows, Eigen::Index cols, Init init, Eigen::Index fan_in = 0) {
    if (rows <= 0 || cols <= 0) throw InputError("ParamLayout: tensor '" + name + "' has an empty shape");
    for (const auto& s : specs_)
      if (s.name == name) throw InputError("ParamLayout: duplicate tensor name '" + name + "'");
    ParamSpec s;
    s.name = name;
    s.ref.offset = size_;
    s.ref.rows = rows;
    s.ref.cols = cols;
    s.init = init;
    s.fan_in = fan_in > 0 ? fan_in : rows;
    size_ += s.ref.size();
    specs_.push_back(s);
    return s.ref;
  }
  std::size_t size() const { return size_; }
  const std::vector<ParamSpec>& specs() const { return specs_; }

 private:
  std::vector<ParamSpec> specs_;
  std::size_t size_ = 0;
};

// Read-only and writable views of one tensor inside a flat array.
template <typename Scalar>
Eigen::Map<const Matrix<Scalar>> view(const Scalar* buffer, const ParamRef& r) {
  return Eigen::Map<const Matrix<Scalar>>(buffer + r.offset, r.rows, r.cols);
}
template <typename Scalar>
Eigen::Map<Matrix<Scalar>> view(Scalar* buffer, const ParamRef& r) {
  return Eigen::Map<Matrix<Scalar>>(buffer + r.offset, r.rows, r.cols);
}

// Fills values (layout.size() scalars) following each tensor's Init, drawing from rng in
// layout order (so one seed gives one set of weights on every platform: the uniform draw
// is computed from raw 64-bit outputs, not through std::uniform_real_distribution).
template <typename Scalar>
void init_params(const ParamLayout& layout, Scalar* values, std::mt19937_64& rng) {
  for (const auto& s : layout.specs()) {
    auto v = view(values, s.ref);
    switch (s.init) {
      case Init::Zero:
        v.setZero();
        break;
      case Init::One:
        v.setOnes();
        break;
      case Init::KaimingUniform: {
        const double bound = std::sqrt(6.0 / static_cast<double>(s.fan_in));
        for (Eigen::Index i = 0; i < v.size(); ++i) {
          const double u = static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0);  // [0, 1)
          v.data()[i] = static_cast<Scalar>((2.0 * u - 1.0) * bound);
        }
        break;
      }
    }
  }
}

}  // namespace gfm::nn
