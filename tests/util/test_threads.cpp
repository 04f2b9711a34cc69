// The library's parallel loop (src/util/threads.h): every index runs once, also after another
// has failed, and the exception rethrown is that of the lowest failing index, whatever the
// threads and their timing.
#include "util/threads.h"

#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
#include <string>
#include <vector>

using namespace gfm;

TEST(ParallelFor, RunsEveryIndexOnce) {
  for (int threads : {1, 2, 3}) {
    std::vector<std::atomic<int>> runs(1000);
    parallel_for(1000, threads, [&](int i) { ++runs[static_cast<size_t>(i)]; });
    for (const auto& r : runs) EXPECT_EQ(r.load(), 1) << threads << " threads";
  }
  parallel_for(0, 2, [](int) { FAIL() << "no index to run"; });
}

TEST(ParallelFor, RethrowsTheLowestFailingIndexAfterRunningTheOthers) {
  for (int threads : {1, 2, 4}) {
    for (int round = 0; round < 20; ++round) {
      std::atomic<int> ran{0};
      try {
        parallel_for(64, threads, [&](int i) {
          ++ran;
          // The late indices fail at once, index 7 only after a wait, so that on several
          // threads a later index fails first in time.
          if (i == 7) {
            volatile double x = 0;
            for (int k = 0; k < 200000; ++k) x = x + 1e-9 * k;
            throw std::runtime_error("index 7");
          }
          if (i >= 40 && i % 3 == 0) throw std::runtime_error("index " + std::to_string(i));
        });
        FAIL() << "no exception";
      } catch (const std::runtime_error& e) {
        EXPECT_STREQ(e.what(), "index 7") << threads << " threads, round " << round;
      }
      EXPECT_EQ(ran.load(), 64) << threads << " threads";
    }
  }
}
