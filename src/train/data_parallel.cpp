#include "train/data_parallel.h"

#include <algorithm>
#include <numeric>
#include <string>

#include "gfm/util/error.h"
#include "train/random.h"

namespace gfm::training {

std::vector<int> deal_by_points(const std::vector<long>& points, int ranks) {
  std::vector<int> order(points.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return points[static_cast<size_t>(a)] > points[static_cast<size_t>(b)]; });
  std::vector<long> load(static_cast<size_t>(ranks), 0);
  std::vector<int> owner(points.size(), 0);
  for (int q : order) {
    const int r = static_cast<int>(std::min_element(load.begin(), load.end()) - load.begin());
    owner[static_cast<size_t>(q)] = r;
    load[static_cast<size_t>(r)] += points[static_cast<size_t>(q)];
  }
  return owner;
}

long network_points(const nn::PreparedShape& s) {
  if (s.pyramid.levels.empty()) return s.size();  // a backbone on the vertices
  long n = 0;
  for (const auto& level : s.pyramid.levels) n += static_cast<long>(level.size());
  return n;
}

std::vector<std::pair<int, int>> batch_pairs_of(const std::vector<int>& order, long b, int batch_pairs, int n) {
  const long num_pairs = static_cast<long>(order.size());
  std::vector<std::pair<int, int>> pairs;
  for (long q = b * batch_pairs; q < std::min<long>((b + 1) * batch_pairs, num_pairs); ++q)
    pairs.push_back(ordered_pair(order[static_cast<size_t>(q)], n));
  return pairs;
}

std::vector<int> shapes_of(const std::vector<std::pair<int, int>>& pairs) {
  std::vector<int> ids;
  for (const auto& [i, j] : pairs)
    for (int s : {i, j})
      if (std::find(ids.begin(), ids.end(), s) == ids.end()) ids.push_back(s);
  return ids;
}

void check_batches_fill_ranks(std::uint64_t seed, int epochs, int n, int batch_pairs, int ranks) {
  const int num_pairs = n * (n - 1);
  const long per_epoch = (num_pairs + batch_pairs - 1) / batch_pairs;
  for (int e = 0; e < epochs; ++e) {
    std::mt19937_64 order_rng = stream(seed, kPairOrder, static_cast<std::uint64_t>(e));
    const std::vector<int> order = permutation(num_pairs, order_rng);
    for (long b = 0; b < per_epoch; ++b) {
      const size_t shapes = shapes_of(batch_pairs_of(order, b, batch_pairs, n)).size();
      if (static_cast<int>(shapes) < ranks)
        throw InputError("batch " + std::to_string(b) + " of epoch " + std::to_string(e + 1) + " has " +
                         std::to_string(shapes) + " shapes for " + std::to_string(ranks) +
                         " MPI ranks (each rank needs one): use fewer ranks or a larger --batch-pairs");
    }
  }
}

}  // namespace gfm::training
