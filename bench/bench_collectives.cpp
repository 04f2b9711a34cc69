// The gradient's collectives of data-parallel training, timed on their own: one all-reduce
// of the whole float buffer (gfm::mpi::sum_in_place) against the split update's pair of a
// reduce-scatter (gfm::mpi::sum_own_slice, a ring of MPI_Sendrecv) and an all-gather
// (gfm::mpi::gather_slices), and, for reference, Open MPI's own MPI_Reduce_scatter of the
// same slices. Median over the repetitions, each started after a barrier, on rank 0.
//
//   mpirun --oversubscribe -np 2 build/bench/bench_collectives [WEIGHTS ...]
//
// WEIGHTS defaults to the default widths' 1036896 and the paper widths' 16339584.
#include <mpi.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "gfm/nn/optim.h"
#include "gfm/util/mpi.h"

namespace {

template <typename F>
double median_ms(int reps, F&& f) {
  std::vector<double> t;
  for (int i = 0; i < reps; ++i) {
    MPI_Barrier(MPI_COMM_WORLD);
    const auto t0 = std::chrono::steady_clock::now();
    f();
    t.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  gfm::mpi::Session session(&argc, &argv);
  if (gfm::mpi::size() < 2) {
    std::fprintf(stderr, "bench_collectives: run it under mpirun with 2 or more ranks\n");
    return 2;
  }
  std::vector<std::size_t> sizes;
  for (int i = 1; i < argc; ++i) sizes.push_back(std::strtoull(argv[i], nullptr, 10));
  if (sizes.empty()) sizes = {1036896, 16339584};
  const std::size_t align = gfm::nn::Optimizer<float>::kSliceAlignment;
  const int R = gfm::mpi::size(), r = gfm::mpi::rank();
  if (r == 0) std::printf("%d ranks; median ms over the repetitions\n", R);
  for (const std::size_t n : sizes) {
    const int reps = n > 4000000 ? 30 : 300;
    // Zeros: the sums stay zero over any number of repetitions (values that each sum doubled
    // would reach infinity), and adding them costs what adding any normal floats costs.
    std::vector<float> values(n, 0.0f);
    std::vector<int> counts(static_cast<size_t>(R));
    for (int q = 0; q < R; ++q)
      counts[static_cast<size_t>(q)] =
          static_cast<int>(gfm::mpi::slice_begin(n, align, q + 1) - gfm::mpi::slice_begin(n, align, q));
    std::vector<float> mine(static_cast<size_t>(counts[static_cast<size_t>(r)]));
    const double all = median_ms(reps, [&] { gfm::mpi::sum_in_place(values.data(), n); });
    const double ring = median_ms(reps, [&] { gfm::mpi::sum_own_slice(values.data(), n, align); });
    const double gather = median_ms(reps, [&] { gfm::mpi::gather_slices(values.data(), n, align); });
    const double ompi = median_ms(reps, [&] {
      MPI_Reduce_scatter(values.data(), mine.data(), counts.data(), MPI_FLOAT, MPI_SUM, MPI_COMM_WORLD);
    });
    if (r == 0)
      std::printf(
          "%zu floats (%.1f MB): all-reduce %.3f | reduce-scatter ring %.3f + all-gather %.3f = %.3f | "
          "MPI_Reduce_scatter %.3f\n",
          n, 4e-6 * static_cast<double>(n), all, ring, gather, ring + gather, ompi);
  }
  return 0;
}
