// Two processes of a data-parallel step, simulated by two threads of one test: each thread
// calls the sum of its rank, which waits for the other rank's call and hands both the same
// element-wise total (rank 0's entry plus rank 1's, so both get the same bits, as an
// all-reduce does). A rank that fails (an exception, vectors of different lengths) or that
// returns while the other still waits for it breaks the rendezvous, so that no rank can wait
// forever: the waiting rank throws instead.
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

  // Runs f(0) and f(1) on two threads. If either fails, rethrows the failure of the rank that
  // failed first (the other rank's is then only "the other rank failed").
  void run(const std::function<void(int)>& f) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      arrived_ = 0;
      broken_ = false;
      first_failure_ = -1;
      finished_[0] = finished_[1] = false;
    }
    std::exception_ptr error[2];
    auto body = [&](int rank) {
      try {
        f(rank);
      } catch (...) {
        error[rank] = std::current_exception();
        std::lock_guard<std::mutex> lock(mutex_);
        if (first_failure_ < 0) first_failure_ = rank;
        broken_ = true;
      }
      std::lock_guard<std::mutex> lock(mutex_);
      finished_[rank] = true;
      wake_.notify_all();
    };
    std::thread other(body, 1);
    body(0);
    other.join();
    if (first_failure_ >= 0) std::rethrow_exception(error[first_failure_]);
  }

  long rendezvous() const { return rounds_; }  // sums completed so far

 private:
  void meet(int rank, std::vector<double>& v) {
    std::unique_lock<std::mutex> lock(mutex_);
    const auto fail = [&](const char* why) {
      if (first_failure_ < 0) first_failure_ = rank;
      broken_ = true;
      wake_.notify_all();
      throw std::runtime_error(why);
    };
    if (broken_ || finished_[1 - rank]) fail("the other rank failed or returned without this sum");
    const long round = rounds_;
    slot_[rank] = &v;
    if (++arrived_ == 2) {
      std::vector<double>& a = *slot_[0];
      std::vector<double>& b = *slot_[1];
      arrived_ = 0;
      if (a.size() != b.size()) fail("the two ranks summed vectors of different lengths");
      for (size_t i = 0; i < a.size(); ++i) a[i] = b[i] = a[i] + b[i];
      ++rounds_;
      wake_.notify_all();
      return;
    }
    wake_.wait(lock, [&] { return rounds_ != round || broken_ || finished_[1 - rank]; });
    if (rounds_ == round) {
      // Not summed: the other rank failed (its failure is the first), or it returned.
      if (broken_) throw std::runtime_error("the other rank failed");
      fail("the other rank returned without this sum");
    }
  }

  std::mutex mutex_;
  std::condition_variable wake_;
  std::vector<double>* slot_[2] = {nullptr, nullptr};
  int arrived_ = 0;
  long rounds_ = 0;
  bool broken_ = false;
  bool finished_[2] = {false, false};
  int first_failure_ = -1;
};

}  // namespace gfm::test
