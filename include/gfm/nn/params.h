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
#include <cstddef>
#include <random>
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
  // Throws InputError on an empty shape or a name already taken. fan_in: Kaiming's fan-in
  // (0: rows).
  ParamRef add(const std::string& name, Eigen::Index rows, Eigen::Index cols, Init init, Eigen::Index fan_in = 0);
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
void init_params(const ParamLayout& layout, Scalar* values, std::mt19937_64& rng);
// Compiled for float and double, in src/nn/params.cpp.
extern template void init_params(const ParamLayout&, float*, std::mt19937_64&);
extern template void init_params(const ParamLayout&, double*, std::mt19937_64&);

}  // namespace gfm::nn
