// The tools under mpirun: gfm-match's batch mode split over two ranks writes the files one
// process writes, a rank that fails ends every rank with a message naming it, and the tools
// that do not split their work refuse several ranks.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>

#include "gfm/data/synth.h"
#include "gfm/util/mpi.h"
#include "test_util.h"

using gfm::test::app;
using gfm::test::run;
using gfm::test::slurp;
using gfm::test::TempDir;

namespace {

// mpirun as the scripts call it: root and more ranks than cores are allowed, one thread each.
std::string mpirun(int ranks) {
  return "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1 mpirun --oversubscribe -np " +
         std::to_string(ranks) + " ";
}

bool have_mpirun() { return gfm::mpi::built_with_mpi() && std::system("command -v mpirun >/dev/null 2>&1") == 0; }

// Six small shapes, four of them in the test split (six pairs).
std::string small_dataset(const TempDir& dir) {
  gfm::SynthOptions so;
  so.num_shapes = 6;
  so.num_test = 4;
  so.base_levels = 3;
  so.edge_length = 0.08;
  so.num_samples = 200;
  const std::string r = dir.file("data");
  gfm::write_synth_dataset(r, gfm::make_synth_family(so), so.num_test);
  return r;
}

std::vector<std::string> files_in(const std::string& folder) {
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(folder)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace

TEST(MpiApp, BatchMatchOverTwoRanksWritesTheOneRankFiles) {
  if (!have_mpirun()) GTEST_SKIP() << "no MPI in this build, or no mpirun";
  TempDir dir;
  const std::string data = small_dataset(dir);
  for (const char* d : {"one", "two", "cache1", "cache2"}) std::filesystem::create_directories(dir.file(d));
  const std::string args = " --dataset " + data + " --split test --k-store 60 --zoomout 20:40:1 --threads 1 -q";
  ASSERT_EQ(run(app("gfm-match") + args + " --out-dir " + dir.file("one") + " --cache-dir " + dir.file("cache1"), dir), 0)
      << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(mpirun(2) + app("gfm-match") + args + " --out-dir " + dir.file("two") + " --cache-dir " + dir.file("cache2"),
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  const auto one = files_in(dir.file("one")), two = files_in(dir.file("two"));
  ASSERT_EQ(one.size(), 6u);
  ASSERT_EQ(one, two);
  for (const std::string& f : one) EXPECT_EQ(slurp(dir.file("one/" + f)), slurp(dir.file("two/" + f))) << f;
  // Each shape's basis was computed once, on one rank: one cache entry per shape.
  EXPECT_EQ(files_in(dir.file("cache2")), files_in(dir.file("cache1")));
}

TEST(MpiApp, AFailingRankEndsEveryRank) {
  if (!have_mpirun()) GTEST_SKIP() << "no MPI in this build, or no mpirun";
  TempDir dir;
  const std::string data = small_dataset(dir);
  std::filesystem::create_directories(dir.file("maps"));
  // The second test shape is damaged: the rank that reads it fails, the other must not hang.
  const std::string bad = data + "/off/synth_003.off";
  std::ofstream(bad) << "OFF\n3 1 0\n0 0 0\n1 0 0\n";
  const auto t0 = std::chrono::steady_clock::now();
  const int rc = run(mpirun(2) + app("gfm-match") + " --dataset " + data + " --split test --out-dir " + dir.file("maps") +
                         " --cache-dir " + dir.file("cache") + " --k-store 60 --zoomout 20:40:1 --threads 1 -q",
                     dir);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::string err = slurp(dir.file("stderr.txt"));
  EXPECT_NE(rc, 0) << err;
  EXPECT_LT(seconds, 30.0) << err;
  EXPECT_NE(err.find("gfm-match: rank "), std::string::npos) << err;
  EXPECT_NE(err.find("synth_003.off: truncated"), std::string::npos) << err;
}

TEST(MpiApp, ToolsThatDoNotSplitRefuseSeveralRanks) {
  if (!have_mpirun()) GTEST_SKIP() << "no MPI in this build, or no mpirun";
  TempDir dir;
  EXPECT_NE(run(mpirun(2) + app("gfm-eval") + " --help", dir), 0);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("does not split its work over MPI ranks"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
  // One rank under mpirun is a single process.
  EXPECT_EQ(run(mpirun(1) + app("gfm-eval") + " --help", dir), 0) << slurp(dir.file("stderr.txt"));
}
