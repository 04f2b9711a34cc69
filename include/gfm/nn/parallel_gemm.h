// The GEMM every layer of gfm::nn runs on: one Eigen product split over an OpenMP team.
// A header of its own because it is generic over Eigen expressions (a matrix, a Map, a
// transpose), and bench/network times it against Eigen's own threading.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#ifdef _OPENMP
#include <omp.h>
#endif

namespace gfm::nn::detail {

// C = A B, or C += A B when accumulate, split over the threads of an OpenMP team into
// blocks of rows of C (blocks of columns when C is wider than tall); each block is one
// single-threaded Eigen GEMM, so no two threads write the same entry. Small products run
// on the calling thread. C: an lvalue (a matrix or a Map).
template <typename CD, typename AD, typename BD>
void parallel_gemm(Eigen::MatrixBase<CD>& C, const Eigen::MatrixBase<AD>& A, const Eigen::MatrixBase<BD>& B,
                   bool accumulate) {
  const Eigen::Index m = C.rows(), n = C.cols();
  const bool by_rows = m >= n;
  const double flops = 2.0 * static_cast<double>(m) * static_cast<double>(n) * static_cast<double>(A.cols());
#pragma omp parallel if (flops > 4e6)
  {
    int nt = 1, t = 0;
#ifdef _OPENMP
    nt = omp_get_num_threads();
    t = omp_get_thread_num();
#endif
    const Eigen::Index len = by_rows ? m : n;
    // Block edges on multiples of 16 keep the GEMM micro-kernels on full panels.
    const Eigen::Index chunk = ((len + nt - 1) / nt + 15) / 16 * 16;
    const Eigen::Index b0 = std::min<Eigen::Index>(len, chunk * t);
    const Eigen::Index b1 = std::min<Eigen::Index>(len, b0 + chunk);
    if (b1 > b0) {
      if (by_rows) {
        auto c = C.middleRows(b0, b1 - b0);
        if (accumulate)
          c.noalias() += A.middleRows(b0, b1 - b0) * B;
        else
          c.noalias() = A.middleRows(b0, b1 - b0) * B;
      } else {
        auto c = C.middleCols(b0, b1 - b0);
        if (accumulate)
          c.noalias() += A * B.middleCols(b0, b1 - b0);
        else
          c.noalias() = A * B.middleCols(b0, b1 - b0);
      }
    }
  }
}

}  // namespace gfm::nn::detail
