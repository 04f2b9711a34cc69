// Two processes of a data-parallel step, simulated by two threads of one test: each thread
// calls the sum of its rank, which waits for the other rank's call and hands both the same
// element-wise total (rank 0's entry plus rank 1's, so both get the same bits, as an
// all-reduce does). A rank that fails (an exception, or vectors of different lengths) breaks
// the rendezvous so that the other one cannot wait forever.
#pragma once

#include <condition_variable>
#include <exception>
#include <functional>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

#include "gfm/nn/layers.h"

namespace gfm::test {

class TwoProcesses {
 public:
  // The in-place sum that rank r (0 or 1) hands to the code under test.
  nn::AcrossProcesses sum(int rank) {
    return [this, rank](std::vector<double>& v) { meet(rank, v); };
  }

  // Runs f(0) and f(1) on two threads and rethrows the first exception either raised.
  void run(const std::function<void(int)>& f) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      arrived_ = 0;
      broken_ = false;
    }
    std::exception_ptr error[2];
    auto body = [&](int rank) {
      try {
        f(rank);
      } catch (...) {
        error[rank] = std::current_exception();
        std::lock_guard<std::mutex> lock(mutex_);
        broken_ = true;
        wake_.notify_all();
      }
    };
    std::thread other(body, 1);
    body(0);
    other.join();
    for (const std::exception_ptr& e : error)
      if (e) std::rethrow_exception(e);
  }

  long rendezvous() const { return rounds_; }  // sums completed so far

 private:
  void meet(int rank, std::vector<double>& v) {
    std::unique_lock<std::mutex> lock(mutex_);
    if (broken_) throw std::runtime_error("the other rank failed");
    const long round = rounds_;
    slot_[rank] = &v;
    if (++arrived_ == 2) {
      std::vector<double>& a = *slot_[0];
      std::vector<double>& b = *slot_[1];
      arrived_ = 0;
      ++rounds_;
      if (a.size() != b.size()) {
        broken_ = true;
        wake_.notify_all();
        throw std::runtime_error("the two ranks summed vectors of different lengths");
      }
      for (size_t i = 0; i < a.size(); ++i) a[i] = b[i] = a[i] + b[i];
      wake_.notify_all();
      return;
    }
    wake_.wait(lock, [&] { return rounds_ != round || broken_; });
    if (rounds_ == round) throw std::runtime_error("the other rank failed");
  }

  std::mutex mutex_;
  std::condition_variable wake_;
  std::vector<double>* slot_[2] = {nullptr, nullptr};
  int arrived_ = 0;
  long rounds_ = 0;
  bool broken_ = false;
};

}  // namespace gfm::test
