// KPConv's members for the two scalar types the toolkit uses: float (training and
// matching) and double (gradient tests). include/gfm/nn/kpconv.h declares them extern.
#include "gfm/nn/kpconv.h"

namespace gfm::nn {

template struct KPConv<float>;
template struct KPConv<double>;

}  // namespace gfm::nn
