// bench_network gemm: the machine's GEMM rate (bench/network/main.cpp).
#include "common.h"

namespace bench {

// gemm: the machine's GEMM rate.
void run_gemm(const Options& o) {
  nlohmann::json res = {{"bench", "gemm"}, {"impl", "eigen"}, {"threads", threads()}};
  for (const int n : {512, 1024, 2048}) {
    const Matrix<float> A = random_matrix(n, n, 1), B = random_matrix(n, n, 2);
    Matrix<float> C(n, n);
    const double flops = 2.0 * n * static_cast<double>(n) * n;
    std::vector<double> one, two;
    for (int r = 0; r < o.reps + 1; ++r) {
      double t0 = now();
      C.noalias() = A * B;
      if (r) one.push_back(now() - t0);
      t0 = now();
      gfm::nn::detail::parallel_gemm(C, A, B, false);
      if (r) two.push_back(now() - t0);
    }
    res["gflops_1t_" + std::to_string(n)] = flops / median(one) / 1e9;
    res["gflops_2t_" + std::to_string(n)] = flops / median(two) / 1e9;
  }
  std::printf("%s\n", res.dump().c_str());
}

}  // namespace bench
