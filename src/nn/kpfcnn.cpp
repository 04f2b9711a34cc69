// The network's members for the two scalar types the toolkit uses: float (training and
// matching) and double (gradient tests). include/gfm/nn/kpfcnn.h declares them extern.
#include "gfm/nn/kpfcnn.h"

namespace gfm::nn {

template class KPFCNN<float>;
template class KPFCNN<double>;

}  // namespace gfm::nn
