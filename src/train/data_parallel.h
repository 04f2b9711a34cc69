// Training over several MPI ranks (private to src/train/): which rank runs each shape of a
// batch, and the count and cost of a step's all-reduces (bench/README.md, "Several processes").
#pragma once

#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "gfm/nn/prepared_shape.h"
#include "gfm/util/stopwatch.h"

namespace gfm::training {

// The rank that runs each shape of a batch through the network, the same on every rank:
// the shapes in decreasing order of their points (network_points: the network's cost
// follows them), each to the rank with the fewest points so far, the lower rank on a tie.
// Every rank gets a shape when there are at least as many shapes as ranks.
std::vector<int> deal_by_points(const std::vector<long>& points, int ranks);

// The points the backbone runs a prepared shape's features on, which its cost follows: all
// levels of KPConv's pyramid, or DiffusionNet's vertices.
long network_points(const nn::PreparedShape& s);

// The all-reduces of one step over several ranks: how many, their payload (bytes each rank
// contributes) and their wall time, waits for the other ranks included.
struct SyncCost {
  long calls = 0;
  long bytes = 0;
  double seconds = 0;
  template <typename F>
  void time(std::size_t payload, F&& reduce) {
    Stopwatch watch;
    reduce();
    seconds += watch.lap();
    ++calls;
    bytes += static_cast<long>(payload);
  }
};

// The ordered pair (i, j), j != i, of n shapes that pair index pid in [0, n (n - 1)) stands for.
inline std::pair<int, int> ordered_pair(int pid, int n) {
  const int i = pid / (n - 1);
  int j = pid % (n - 1);
  if (j >= i) ++j;
  return {i, j};
}

// The pairs of batch b (of batch_pairs pairs) of a pair order.
std::vector<std::pair<int, int>> batch_pairs_of(const std::vector<int>& order, long b, int batch_pairs, int n);
// The distinct shapes of some pairs, in order of first use.
std::vector<int> shapes_of(const std::vector<std::pair<int, int>>& pairs);

// Throws InputError unless every batch of every epoch has at least `ranks` distinct shapes
// (the batch's shapes are dealt out to the ranks, at least one to each).
void check_batches_fill_ranks(std::uint64_t seed, int epochs, int n, int batch_pairs, int ranks);

}  // namespace gfm::training
