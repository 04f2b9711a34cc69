// Linear and BatchNorm's members for the two scalar types the toolkit uses: float (training and
// matching) and double (gradient tests). include/gfm/nn/layers.h declares them extern.
#include "gfm/nn/layers.h"

namespace gfm::nn {

template struct Linear<float>;
template struct Linear<double>;
template struct BatchNorm<float>;
template struct BatchNorm<double>;

}  // namespace gfm::nn
