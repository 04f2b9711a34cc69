// The parameter layout and the weights' initialisation (include/gfm/nn/params.h).
#include "gfm/nn/params.h"

#include <cmath>
#include <string>

#include "gfm/util/error.h"

namespace gfm::nn {

ParamRef ParamLayout::add(const std::string& name, Eigen::Index rows, Eigen::Index cols, Init init,
                          Eigen::Index fan_in) {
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

template void init_params(const ParamLayout&, float*, std::mt19937_64&);
template void init_params(const ParamLayout&, double*, std::mt19937_64&);

}  // namespace gfm::nn
