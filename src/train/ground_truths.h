// The ground-truth functional maps of the training pairs (private to src/train/), fitted when a
// batch first needs them.
#pragma once

#include <Eigen/Core>
#include <map>
#include <utility>
#include <vector>

#include "train/data_parallel.h"
#include "train/shapes.h"

namespace gfm::training {

// C_gt per ordered pair of items (the training shapes, then their re-meshed copies). A step's
// new ones are shared out over the threads and, over MPI ranks, the j-th on rank j % R only,
// the results then summed into every rank (a least-squares fit per pair is no small part of a
// step in the first epoch, and every rank needs every pair's). Pairs of two training shapes
// are kept for the rest of the run; a pair with a re-meshed copy in it is kept for its step
// only (with N copies each pair of shapes has (N + 1)^2 of them, and one seldom comes back).
class PairGroundTruths {
 public:
  // items: every item of training, of which the first `originals` are the training shapes.
  PairGroundTruths(const std::vector<DataShape>& items, int originals, int k)
      : items_(items), originals_(originals), k_(k) {}

  // Fits the pairs (a, b) of items that are not kept yet, and forgets the previous step's
  // pairs with a copy. The all-reduce over the ranks is timed into `sync`.
  void fill(const std::vector<std::pair<int, int>>& pairs, SyncCost& sync);
  // The C_gt of a pair that fill() was given at this step.
  const Eigen::MatrixXd& at(int a, int b) const;

 private:
  long key(int a, int b) const { return a * static_cast<long>(items_.size()) + b; }
  bool kept(long key) const;  // both items training shapes

  const std::vector<DataShape>& items_;
  int originals_, k_;
  std::map<long, Eigen::MatrixXd> run_, step_;  // kept for the run; for this step
};

}  // namespace gfm::training
