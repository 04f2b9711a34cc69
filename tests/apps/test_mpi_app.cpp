// The tools under mpirun: gfm-match's batch mode split over two ranks writes the files one
// process writes, a rank that fails ends every rank with a message naming it, and the tools
// that do not split their work refuse several ranks.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <signal.h>
#include <sys/types.h>

#include <nlohmann/json.hpp>

#include "gfm/data/synth.h"
#include "gfm/mesh/mesh.h"
#include "gfm/nn/model_file.h"
#include "gfm/nn/optim.h"
#include "gfm/util/mpi.h"
#include "synth_data.h"
#include "test_util.h"

using gfm::test::app;
using gfm::test::run;
using gfm::test::slurp;
using gfm::test::TempDir;

namespace {

// mpirun as the scripts call it: root and more ranks than cores are allowed, one thread each.
// Under AddressSanitizer the ranks run without its leak check: Open MPI unloads its plugins
// before exit, and the blocks they keep are then reported with stacks that cannot be told apart
// from the toolkit's. The same tools keep the check in this suite's one-process runs.
std::string mpirun(int ranks) {
#ifdef GFM_TEST_UNDER_ASAN
  const std::string leaks = "ASAN_OPTIONS=\"${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=0\" ";
#else
  const std::string leaks;
#endif
  return leaks +
         "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1 mpirun --oversubscribe -np " +
         std::to_string(ranks) + " ";
}

bool have_mpirun() { return gfm::mpi::built_with_mpi() && std::system("command -v mpirun >/dev/null 2>&1") == 0; }

// Six small shapes, num_test of them in the test split (four: six test pairs, for matching;
// two: four training shapes, for training).
std::string small_dataset(const TempDir& dir, int num_test = 4) {
  return gfm::test::write_small_dataset(dir.file("data"), 6, num_test);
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
  ASSERT_EQ(run(app("gfm-match") + args + " --out-dir " + dir.file("one") + " --cache-dir " + dir.file("cache1"), dir),
            0)
      << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(
      run(mpirun(2) + app("gfm-match") + args + " --out-dir " + dir.file("two") + " --cache-dir " + dir.file("cache2"),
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
  const int rc =
      run(mpirun(2) + app("gfm-match") + " --dataset " + data + " --split test --out-dir " + dir.file("maps") +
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
  const std::string refusal = "does not split its work over MPI ranks";
  EXPECT_NE(run(mpirun(2) + app("gfm-synth") + " " + dir.file("x"), dir), 0);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find(refusal), std::string::npos) << slurp(dir.file("stderr.txt"));
  // gfm-eval splits its dataset mode, not one pair.
  const std::string data = small_dataset(dir);
  const std::string mesh = data + "/off/synth_000.off", vts = data + "/corres/synth_000.vts";
  const std::string map = dir.write("identity.map", [&] {
    std::string text;
    for (int v = 0; v < gfm::read_mesh(mesh).num_vertices(); ++v) text += std::to_string(v) + "\n";
    return text;
  }());
  const std::string pair = " pair --map " + map + " --source " + mesh + " --target " + mesh + " --source-vts " + vts +
                           " --target-vts " + vts + " --no-cache -q";
  EXPECT_NE(run(mpirun(2) + app("gfm-eval") + pair, dir), 0);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find(refusal), std::string::npos) << slurp(dir.file("stderr.txt"));
  // One rank under mpirun is a single process.
  EXPECT_EQ(run(mpirun(1) + app("gfm-eval") + pair, dir), 0) << slurp(dir.file("stderr.txt"));
}

// gfm-eval's dataset mode over two ranks (each target shape's maps on one rank, with its own
// geodesics): the same printed rows and summary, and the same files, as one process.
TEST(MpiApp, DatasetEvaluationOverTwoRanksWritesTheOneRankResults) {
  if (!have_mpirun()) GTEST_SKIP() << "no MPI in this build, or no mpirun";
  TempDir dir;
  const std::string data = small_dataset(dir);
  std::filesystem::create_directories(dir.file("maps"));
  ASSERT_EQ(
      run(app("gfm-match") + " --dataset " + data + " --split test --k-store 60 --zoomout 20:40:1 --threads 1 -q" +
              " --out-dir " + dir.file("maps") + " --cache-dir " + dir.file("cache"),
          dir),
      0)
      << slurp(dir.file("stderr.txt"));
  const auto eval = [&](const std::string& launcher, const std::string& name) {
    const std::string cmd = launcher + app("gfm-eval") + " dataset --root " + data + " --maps " + dir.file("maps") +
                            " --split test --cache-dir " + dir.file("geo-" + name) + " --threads 1 -q --csv " +
                            dir.file(name + ".csv") + " --pairs-csv " + dir.file(name + "-pairs.csv") + " --json " +
                            dir.file(name + ".json");
    EXPECT_EQ(run(cmd, dir), 0) << slurp(dir.file("stderr.txt"));
    std::filesystem::rename(dir.file("stdout.txt"), dir.file(name + ".txt"));
  };
  eval("", "one");
  eval(mpirun(2), "two");
  EXPECT_EQ(slurp(dir.file("two.txt")), slurp(dir.file("one.txt")));
  EXPECT_NE(slurp(dir.file("one.txt")).find("synth_"), std::string::npos) << slurp(dir.file("one.txt"));
  EXPECT_EQ(slurp(dir.file("two.csv")), slurp(dir.file("one.csv")));
  EXPECT_EQ(slurp(dir.file("two-pairs.csv")), slurp(dir.file("one-pairs.csv")));
  // The JSON summaries agree but for the wall times.
  auto untimed = [](nlohmann::json j) {
    j.erase("seconds");
    if (j.contains("oracle"))
      for (const char* k : {"seconds", "seconds_local", "seconds_rows"}) j["oracle"].erase(k);
    return j;
  };
  const auto j1 = nlohmann::json::parse(slurp(dir.file("one.json"))),
             j2 = nlohmann::json::parse(slurp(dir.file("two.json")));
  EXPECT_EQ(untimed(j2), untimed(j1));
  // Each target's geodesics were cached by the one rank that evaluated it.
  EXPECT_EQ(files_in(dir.file("geo-two")), files_in(dir.file("geo-one")));
}

namespace {

std::vector<float> model_weights(const std::string& path) { return gfm::nn::load_model(path).weights; }

// gfm-train's arguments for a tiny model on small_dataset(dir, 2), all but --output.
std::string training_args(const TempDir& dir, int epochs) {
  const std::string data = small_dataset(dir, 2);
  return " --dataset " + data + " --cache-dir " + dir.file("cache") + " --batch-pairs 4 --epochs " +
         std::to_string(epochs) + " --widths 8,16,32 --out-features 16 --k 8 --dl 0.08 --threads 1 --val-pairs 0 -q";
}

// The standard output of a shell command.
std::string slurp_command(const std::string& cmd) {
  std::string out;
  if (FILE* p = popen((cmd + " 2>/dev/null").c_str(), "r")) {
    char buf[256];
    while (std::fgets(buf, sizeof buf, p)) out += buf;
    pclose(p);
  }
  return out;
}

std::size_t lines_in(const std::string& path) {
  const std::string text = slurp(path);
  return static_cast<std::size_t>(std::count(text.begin(), text.end(), '\n'));
}

// The processes whose command line mentions `needle` and whose environment has `variable`.
std::vector<pid_t> processes_with(const std::string& needle, const std::string& variable) {
  std::vector<pid_t> found;
  for (const auto& e : std::filesystem::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.empty() || !std::all_of(name.begin(), name.end(), [](char c) { return c >= '0' && c <= '9'; })) continue;
    const std::string cmdline = slurp(e.path().string() + "/cmdline"), environ = slurp(e.path().string() + "/environ");
    if (cmdline.find(needle) == std::string::npos) continue;
    if (('\0' + environ).find('\0' + variable + '\0') == std::string::npos) continue;
    found.push_back(static_cast<pid_t>(std::stol(name)));
  }
  return found;
}

double relative_difference(const std::vector<float>& a, const std::vector<float>& b) {
  double d = 0, n = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    d += (double(a[i]) - double(b[i])) * (double(a[i]) - double(b[i]));
    n += double(a[i]) * double(a[i]);
  }
  return std::sqrt(d / n);
}

}  // namespace

// Two ranks, each running half of every batch's shapes through the network, with batch norm's
// statistics and the gradients summed over both: the weights of the one-process run of the
// same batches, up to float rounding (the sums run in another order). Adam is split: each
// rank updates its slice of the weights, then gathers the rest. Only rank 0 writes the
// run folder; a run stopped and resumed on two ranks repeats the uninterrupted one bit for bit.
TEST(MpiApp, DataParallelTrainingMatchesOneProcess) {
  if (!have_mpirun()) GTEST_SKIP() << "no MPI in this build, or no mpirun";
  TempDir dir;
  const std::string args = training_args(dir, 2) + " --output ";
  ASSERT_EQ(run(app("gfm-train") + args + dir.file("one"), dir), 0) << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(mpirun(2) + app("gfm-train") + args + dir.file("two"), dir), 0) << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(files_in(dir.file("one")), files_in(dir.file("two")));
  const auto w1 = model_weights(dir.file("one/model.gfm")), w2 = model_weights(dir.file("two/model.gfm"));
  ASSERT_EQ(w1.size(), w2.size());
  // Adam is split over the ranks in whole blocks (optim.h): the model has enough of them for
  // both ranks to update a part.
  ASSERT_GT(w2.size(), 2 * gfm::nn::Optimizer<float>::kSliceAlignment);
  const double rel = relative_difference(w1, w2);
  std::printf("relative weight difference, 1 process vs 2 ranks, after 6 steps: %.3g\n", rel);
  EXPECT_LT(rel, 1e-3);  // measured: 1.2e-4 to 1.4e-4 (the first step's losses differ by 1e-7 to 6e-7)
  // The first step's loss: the same up to float rounding of the batch-norm sums.
  const auto first_loss = [](const std::string& log) {
    return nlohmann::json::parse(log.substr(0, log.find('\n')))["loss"].get<double>();
  };
  const double l1 = first_loss(slurp(dir.file("one/log.jsonl"))), l2 = first_loss(slurp(dir.file("two/log.jsonl")));
  std::printf("first step's loss, 1 process vs 2 ranks: relative difference %.3g\n", std::abs(l1 - l2) / l1);
  EXPECT_NEAR(l1, l2, 1e-5 * l1);
  // Each step's phases (log.jsonl "phase_seconds"), on one process and on rank 0 of two: all
  // eight, none negative, the network's phases measurable in every step and the layer's over
  // the run, and together no longer than the step (the time between two rows of a run that was
  // not resumed: "seconds" restarts with the process; checkpoints fall between the phases).
  for (const std::string run_dir : {"one", "two"}) {
    std::istringstream steps(slurp(dir.file(run_dir + "/log.jsonl")));
    double previous = 0, pairs = 0;
    int rows = 0;
    for (std::string line; std::getline(steps, line);) {
      const nlohmann::json row = nlohmann::json::parse(line);
      if (!row.contains("loss")) continue;
      ++rows;
      ASSERT_TRUE(row.contains("phase_seconds")) << line;
      const nlohmann::json& ph = row["phase_seconds"];
      double sum = 0;
      for (const char* name :
           {"augment", "ground_truth", "forward", "coefficients", "pairs", "backward", "gradient_sum", "optimizer"}) {
        ASSERT_TRUE(ph.contains(name)) << name << " in " << line;
        EXPECT_GE(ph[name].get<double>(), 0.0) << name << " in " << line;
        sum += ph[name].get<double>();
      }
      for (const char* name : {"forward", "backward"}) EXPECT_GT(ph[name].get<double>(), 0.0) << line;
      pairs += ph["pairs"].get<double>();
      const double now = row["seconds"].get<double>();
      EXPECT_LE(sum, now - previous + 1e-6) << line;
      previous = now;
    }
    EXPECT_EQ(rows, 6) << run_dir;
    EXPECT_GT(pairs, 0.0) << run_dir;
  }
  // The two-rank log counts each step's all-reduces: the float gradient (4 bytes per weight),
  // batch norm's double sums, the batch's spectral coefficients (k * d + 2 doubles per shape,
  // k = 8, d = 16) and, in the first epoch, the new pairs' C_gt (k by k doubles); one process
  // logs none.
  const std::string log1 = slurp(dir.file("one/log.jsonl"));
  EXPECT_EQ(nlohmann::json::parse(log1.substr(0, log1.find('\n'))).count("allreduce_bytes"), 0u);
  std::vector<long> rest;  // each step's bytes but the coefficients'
  std::istringstream rows(slurp(dir.file("two/log.jsonl")));
  for (std::string line; std::getline(rows, line);) {
    const nlohmann::json row = nlohmann::json::parse(line);
    if (!row.contains("loss")) continue;
    ASSERT_TRUE(row.contains("allreduce_bytes")) << line;
    const long bytes = row["allreduce_bytes"].get<long>();
    EXPECT_GT(bytes, static_cast<long>(4 * w2.size())) << line;
    EXPECT_GT(row["allreduce_calls"].get<long>(), 1) << line;
    EXPECT_GE(row["allreduce_seconds"].get<double>(), 0.0) << line;
    // Each rank's own work in the step, waits excluded: one positive entry per rank.
    ASSERT_TRUE(row.contains("rank_busy_seconds")) << line;
    ASSERT_EQ(row["rank_busy_seconds"].size(), 2u) << line;
    for (const auto& b : row["rank_busy_seconds"]) EXPECT_GT(b.get<double>(), 0.0) << line;
    rest.push_back(bytes - row["batch_shapes"].get<long>() * (8 * 16 + 2) * 8);
  }
  // 6 steps of 4 pairs over 12 ordered pairs: the first step's 4 pairs are all new, the second
  // epoch's are all known.
  ASSERT_EQ(rest.size(), 6u);
  EXPECT_EQ(rest[0], rest[5] + 4 * 8 * 8 * 8);
  EXPECT_EQ(rest[3], rest[5]);
  EXPECT_EQ(rest[4], rest[5]);
  nlohmann::json c1 = nlohmann::json::parse(slurp(dir.file("one/config.json")));
  nlohmann::json c2 = nlohmann::json::parse(slurp(dir.file("two/config.json")));
  c1.erase("output"), c2.erase("output");
  EXPECT_EQ(c1, c2);
  // Stopped after 2 steps and resumed, on two ranks: the same bits as the uninterrupted run.
  ASSERT_EQ(run(mpirun(2) + app("gfm-train") + args + dir.file("three") + " --stop-after 2", dir), 0)
      << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(mpirun(2) + app("gfm-train") + args + dir.file("three") + " --resume", dir), 0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(model_weights(dir.file("three/model.gfm")), w2);
  // Three ranks: the reduce-scatter's ring has three hops and the model's five blocks of
  // weights split unevenly (1, 2, 2): the same weights, up to rounding.
  ASSERT_EQ(run(mpirun(3) + app("gfm-train") + args + dir.file("four"), dir), 0) << slurp(dir.file("stderr.txt"));
  const double rel3 = relative_difference(w1, model_weights(dir.file("four/model.gfm")));
  std::printf("relative weight difference, 1 process vs 3 ranks, after 6 steps: %.3g\n", rel3);
  EXPECT_LT(rel3, 1e-3);

  // Batch norm over each rank's own shapes (--batch-norm rank): no sums inside the network, so
  // fewer collectives in every step, another first loss; on one process it changes nothing.
  ASSERT_EQ(run(mpirun(2) + app("gfm-train") + args + dir.file("five") + " --batch-norm rank", dir), 0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(nlohmann::json::parse(slurp(dir.file("five/config.json")))["batch_norm"], "rank");
  const std::string log5 = slurp(dir.file("five/log.jsonl")), log2 = slurp(dir.file("two/log.jsonl"));
  const nlohmann::json first5 = nlohmann::json::parse(log5.substr(0, log5.find('\n')));
  const nlohmann::json first2 = nlohmann::json::parse(log2.substr(0, log2.find('\n')));
  EXPECT_LT(first5["allreduce_calls"].get<long>(), first2["allreduce_calls"].get<long>() - 4);
  EXPECT_GT(std::abs(first_loss(log5) - l2), 1e-4 * l2);
  ASSERT_EQ(run(app("gfm-train") + args + dir.file("six") + " --batch-norm rank", dir), 0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(model_weights(dir.file("six/model.gfm")), w1);
  // Its weights depend on the ranks, so a checkpoint of two ranks resumes on two ranks only.
  ASSERT_EQ(run(mpirun(2) + app("gfm-train") + args + dir.file("seven") + " --batch-norm rank --stop-after 2", dir), 0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_NE(run(app("gfm-train") + args + dir.file("seven") + " --batch-norm rank --resume", dir), 0);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("made on 2 MPI ranks with batch norm per rank"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(mpirun(2) + app("gfm-train") + args + dir.file("seven") + " --batch-norm rank --resume", dir), 0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(model_weights(dir.file("seven/model.gfm")), model_weights(dir.file("five/model.gfm")));
}

// Re-meshed copies over two ranks (each copy made by one rank into the shared cache, then
// read by both): one cache entry per copy, and the weights of one process.
TEST(MpiApp, DataParallelTrainingWithRemeshedCopiesMatchesOneProcess) {
  if (!have_mpirun()) GTEST_SKIP() << "no MPI in this build, or no mpirun";
  TempDir dir;
  const std::string args = training_args(dir, 1) + " --remesh-copies 2 --output ";
  ASSERT_EQ(run(mpirun(2) + app("gfm-train") + args + dir.file("two"), dir), 0) << slurp(dir.file("stderr.txt"));
  int remeshings = 0;
  for (const std::string& name : files_in(dir.file("cache"))) remeshings += name.rfind("remesh-", 0) == 0;
  EXPECT_EQ(remeshings, 8);  // 4 training shapes, 2 copies each
  ASSERT_EQ(run(app("gfm-train") + args + dir.file("one"), dir), 0) << slurp(dir.file("stderr.txt"));
  const double rel =
      relative_difference(model_weights(dir.file("one/model.gfm")), model_weights(dir.file("two/model.gfm")));
  std::printf("relative weight difference with re-meshed copies, 1 process vs 2 ranks, after 3 steps: %.3g\n", rel);
  EXPECT_LT(rel, 1e-3);
}

// --loss unsupervised over two ranks (the coupling term's sampled features and their
// gradients shared between them): the weights and the first step's terms of one process.
TEST(MpiApp, UnsupervisedTrainingOverTwoRanksMatchesOneProcess) {
  if (!have_mpirun()) GTEST_SKIP() << "no MPI in this build, or no mpirun";
  TempDir dir;
  const std::string args = training_args(dir, 1) + " --loss unsupervised --output ";
  ASSERT_EQ(run(mpirun(2) + app("gfm-train") + args + dir.file("two"), dir), 0) << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(app("gfm-train") + args + dir.file("one"), dir), 0) << slurp(dir.file("stderr.txt"));
  const double rel =
      relative_difference(model_weights(dir.file("one/model.gfm")), model_weights(dir.file("two/model.gfm")));
  std::printf("relative weight difference, unsupervised, 1 process vs 2 ranks, after 3 steps: %.3g\n", rel);
  EXPECT_LT(rel, 1e-3);
  const auto first = [](const std::string& log) { return nlohmann::json::parse(log.substr(0, log.find('\n'))); };
  const nlohmann::json r1 = first(slurp(dir.file("one/log.jsonl"))), r2 = first(slurp(dir.file("two/log.jsonl")));
  ASSERT_TRUE(r1.contains("loss_terms") && r2.contains("loss_terms")) << r1.dump() << "\n" << r2.dump();
  for (const char* term : {"bijectivity", "orthogonality", "coupling"}) {
    const double a = r1["loss_terms"][term].get<double>(), b = r2["loss_terms"][term].get<double>();
    EXPECT_GT(a, 0.0) << term;
    EXPECT_NEAR(a, b, 1e-4 * a) << term;
  }
}

// Validation runs on rank 0 alone, which then loads (and caches) the validation shapes by
// itself while the other ranks go on to the first step: the run ends (no rank waits for the
// other in a collective the other never calls), and validates the weights of one process.
TEST(MpiApp, DataParallelTrainingValidatesOnRankZero) {
  if (!have_mpirun()) GTEST_SKIP() << "no MPI in this build, or no mpirun";
  TempDir dir;
  std::string args = training_args(dir, 2);
  const std::string no_val = " --val-pairs 0";
  ASSERT_NE(args.find(no_val), std::string::npos);
  args.replace(args.find(no_val), no_val.size(), " --val-split test --val-pairs 1");
  args += " --output ";
  ASSERT_EQ(run(app("gfm-train") + args + dir.file("one"), dir), 0) << slurp(dir.file("stderr.txt"));
  std::string launch = mpirun(2);  // with a time limit: a hang fails the test
  launch.insert(launch.find("mpirun --"), "timeout 120 ");
  ASSERT_EQ(run(launch + app("gfm-train") + args + dir.file("two"), dir), 0) << slurp(dir.file("stderr.txt"));
  const auto val_errors = [](const std::string& log) {
    std::vector<double> v;
    std::istringstream rows(log);
    for (std::string line; std::getline(rows, line);) {
      const nlohmann::json row = nlohmann::json::parse(line);
      if (row.contains("val_error")) v.push_back(row["val_error"].get<double>());
    }
    return v;
  };
  const std::vector<double> v1 = val_errors(slurp(dir.file("one/log.jsonl")));
  const std::vector<double> v2 = val_errors(slurp(dir.file("two/log.jsonl")));
  ASSERT_EQ(v1.size(), 2u);  // after each of the 2 epochs
  ASSERT_EQ(v2.size(), v1.size());
  for (size_t e = 0; e < v1.size(); ++e) EXPECT_NEAR(v2[e], v1[e], 1e-3 * v1[e]) << "epoch " << e + 1;
}

// Rank 1 killed with SIGKILL in the middle of a training run: the whole run stops with an
// error within seconds (no rank is left waiting for it), the folder keeps a checkpoint that
// --resume on two ranks continues from, and the resumed run ends with the weights of the run
// that was never interrupted, bit for bit.
TEST(MpiApp, TrainingWithARankKilledResumesFromItsLastCheckpoint) {
  if (!have_mpirun()) GTEST_SKIP() << "no MPI in this build, or no mpirun";
  TempDir dir;
  const std::string args = training_args(dir, 40) + " --checkpoint-every 1 --output ";
  if (slurp_command("mpirun --version").find("Open MPI") == std::string::npos)
    GTEST_SKIP() << "rank 1 is found by Open MPI's OMPI_COMM_WORLD_RANK";
  ASSERT_EQ(run(mpirun(2) + app("gfm-train") + args + dir.file("whole"), dir), 0) << slurp(dir.file("stderr.txt"));
  const std::string out = dir.file("killed");
  const std::string launch = "(" + mpirun(2) + app("gfm-train") + args + out + " >" + dir.file("killed.log") +
                             " 2>&1; echo $? >" + dir.file("killed.rc") + ") &";
  ASSERT_EQ(std::system(launch.c_str()), 0);
  struct Reaper {  // whatever fails below, no run is left training in a removed folder
    std::string out;
    ~Reaper() {
      for (const char* rank : {"OMPI_COMM_WORLD_RANK=0", "OMPI_COMM_WORLD_RANK=1"})
        for (pid_t p : processes_with(out, rank)) kill(p, SIGKILL);
    }
  } reaper{out};
  // Wait until a few steps are done and checkpointed, then kill rank 1.
  const auto wait_for = [](const std::function<bool()>& done, double seconds) {
    const auto t0 = std::chrono::steady_clock::now();
    while (!done()) {
      if (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > seconds) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return true;
  };
  ASSERT_TRUE(wait_for(
      [&] { return std::filesystem::exists(out + "/checkpoint.gfm") && lines_in(out + "/log.jsonl") >= 5; }, 120))
      << slurp(dir.file("killed.log"));
  const std::vector<pid_t> rank1 = processes_with(out, "OMPI_COMM_WORLD_RANK=1");
  ASSERT_EQ(rank1.size(), 1u) << "rank 1 not found (the run may have ended): " << slurp(dir.file("killed.log"));
  ASSERT_EQ(kill(rank1[0], SIGKILL), 0);
  const auto t_kill = std::chrono::steady_clock::now();
  ASSERT_TRUE(wait_for([&] { return !slurp(dir.file("killed.rc")).empty(); }, 60)) << "mpirun did not end";
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_kill).count();
  EXPECT_LT(seconds, 30.0);
  EXPECT_NE(std::stoi(slurp(dir.file("killed.rc"))), 0) << slurp(dir.file("killed.log"));
  EXPECT_TRUE(processes_with(out, "OMPI_COMM_WORLD_RANK=0").empty()) << "rank 0 outlived the run";
  const std::size_t steps_done = lines_in(out + "/log.jsonl");
  EXPECT_LT(steps_done, 120u) << "the run finished before rank 1 was killed";  // 40 epochs of 3 steps
  std::printf("rank 1 killed after %zu of 120 steps; mpirun ended %.2f s later\n", steps_done, seconds);
  ASSERT_EQ(run(mpirun(2) + app("gfm-train") + args + out + " --resume", dir), 0) << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(model_weights(out + "/model.gfm"), model_weights(dir.file("whole/model.gfm")));
}
