#include "train/ground_truths.h"

#include <algorithm>

#include "gfm/util/mpi.h"
#include "util/threads.h"

namespace gfm::training {

bool PairGroundTruths::kept(long k) const {
  const long n = static_cast<long>(items_.size());
  return k / n < originals_ && k % n < originals_;
}

const Eigen::MatrixXd& PairGroundTruths::at(int a, int b) const {
  const long k = key(a, b);
  return kept(k) ? run_.at(k) : step_.at(k);
}

void PairGroundTruths::fill(const std::vector<std::pair<int, int>>& pairs, SyncCost& sync) {
  step_.clear();
  std::vector<long> fresh;
  for (const auto& [a, b] : pairs) {
    const long k = key(a, b);
    if (!run_.count(k) && std::find(fresh.begin(), fresh.end(), k) == fresh.end()) fresh.push_back(k);
  }
  if (fresh.empty()) return;
  const long n = static_cast<long>(items_.size());
  std::vector<Eigen::MatrixXd> C(fresh.size(), Eigen::MatrixXd::Zero(k_, k_));
  parallel_for(static_cast<int>(fresh.size()), 0, [&](int j) {
    if (!mpi::owns(j)) return;
    const size_t ju = static_cast<size_t>(j);
    C[ju] =
        fit_ground_truth(items_[static_cast<size_t>(fresh[ju] / n)], items_[static_cast<size_t>(fresh[ju] % n)], k_);
  });
  if (mpi::size() > 1) {
    const size_t kk = static_cast<size_t>(k_) * static_cast<size_t>(k_);
    std::vector<double> all(fresh.size() * kk);
    for (size_t j = 0; j < fresh.size(); ++j)
      std::copy(C[j].data(), C[j].data() + kk, all.begin() + static_cast<long>(j * kk));
    sync.time(all.size() * sizeof(double), [&] { mpi::sum_in_place(all); });
    for (size_t j = 0; j < fresh.size(); ++j)
      std::copy(all.begin() + static_cast<long>(j * kk), all.begin() + static_cast<long>((j + 1) * kk), C[j].data());
  }
  for (size_t j = 0; j < fresh.size(); ++j) (kept(fresh[j]) ? run_ : step_).emplace(fresh[j], std::move(C[j]));
}

}  // namespace gfm::training
