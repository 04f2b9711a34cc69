// gfm-train and gfm-match --model end to end on a tiny synthetic dataset (made here with
// the library's generator): training, exact resume (after a clean stop and after SIGKILL),
// the NaN guard, configuration errors, model-based matching and batch mode.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "gfm/data/correspondence.h"
#include "gfm/data/synth.h"
#include "gfm/nn/model_file.h"
#include "gfm/spectral/shape.h"
#include "synth_data.h"
#include "test_util.h"

using gfm::test::app;
using gfm::test::run;
using gfm::test::slurp;
using gfm::test::TempDir;

namespace {

// Five small shapes (three for training, two for validation), once for all tests.
const std::string& tiny_dataset() {
  static const TempDir dir;  // removed at exit
  static const std::string root = gfm::test::write_small_dataset(dir.file("tiny"), 5, 2);
  return root;
}

std::string train_args(const std::string& out, const std::string& cache) {
  return app("gfm-train") + " --dataset " + tiny_dataset() + " --output " + out + " --cache-dir " + cache +
         " --batch-pairs 2 --widths 8,16,32 --out-features 16 --k 8 --dl 0.08 --threads 2 -q";
}

std::vector<float> weights(const std::string& model) { return gfm::nn::load_model(model).weights; }

}  // namespace

TEST(TrainApp, TrainsResumesExactlyAndMatches) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "gfm-train not built";
  TempDir dir;
  const std::string cache = dir.file("cache");
  const std::string a = dir.file("a"), b = dir.file("b");
  ASSERT_EQ(run(train_args(a, cache) + " --epochs 3 --checkpoint-every 2 --val-split test --val-pairs 1", dir), 0)
      << slurp(dir.file("stderr.txt"));
  ASSERT_TRUE(std::filesystem::exists(a + "/model.gfm"));
  // The log has one line per step (3 epochs of 3 steps) and one per validation.
  std::ifstream log(a + "/log.jsonl");
  int steps = 0, vals = 0;
  for (std::string line; std::getline(log, line);) (line.find("val_loss") != std::string::npos ? vals : steps)++;
  EXPECT_EQ(steps, 9);
  EXPECT_EQ(vals, 3);

  // Interrupted after 5 steps, resumed: the same weights, bit for bit.
  ASSERT_EQ(
      run(train_args(b, cache) + " --epochs 3 --checkpoint-every 2 --val-split test --val-pairs 1 --stop-after 5", dir),
      0);
  EXPECT_FALSE(std::filesystem::exists(b + "/model.gfm"));
  ASSERT_EQ(run(train_args(b, cache) + " --epochs 3 --checkpoint-every 2 --val-split test --val-pairs 1 --resume", dir),
            0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(weights(a + "/model.gfm"), weights(b + "/model.gfm"));

  // A resumed run must keep the configuration.
  EXPECT_EQ(run(train_args(b, cache) + " --epochs 3 --val-split test --val-pairs 1 --lr-start 0.01 --resume", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("different training configuration (differs in /lr_start)"),
            std::string::npos)
      << slurp(dir.file("stderr.txt"));

  // A fresh run into a folder that holds one is refused, and the run is left as it was;
  // --overwrite replaces it (with the same result as a run into an empty folder).
  const std::string model_before = slurp(a + "/model.gfm"), log_before = slurp(a + "/log.jsonl");
  EXPECT_EQ(run(train_args(a, cache) + " --epochs 1 --val-pairs 0", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find(a + ": holds a run already (model.gfm)"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(slurp(a + "/model.gfm"), model_before);
  EXPECT_EQ(slurp(a + "/log.jsonl"), log_before);
  EXPECT_EQ(
      run(train_args(b, cache) + " --epochs 3 --checkpoint-every 2 --val-split test --val-pairs 1 --overwrite --resume",
          dir),
      2);
  const std::string c = dir.file("c");
  ASSERT_EQ(
      run(train_args(c, cache) + " --epochs 3 --checkpoint-every 2 --val-split test --val-pairs 1 --stop-after 2", dir),
      0);
  ASSERT_EQ(
      run(train_args(c, cache) + " --epochs 3 --checkpoint-every 2 --val-split test --val-pairs 1 --overwrite", dir), 0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(weights(a + "/model.gfm"), weights(c + "/model.gfm"));

  // Matching with the model: one pair, then batch mode over the test split.
  const std::string off = tiny_dataset() + "/off/";
  ASSERT_EQ(run(app("gfm-match") + " " + off + "synth_003.off " + off + "synth_004.off " + dir.file("p.map") +
                    " --model " + a + "/model.gfm --cache-dir " + cache + " -q",
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  const gfm::Mesh m3 = gfm::read_mesh(off + "synth_003.off"), m4 = gfm::read_mesh(off + "synth_004.off");
  const Eigen::VectorXi T = gfm::read_map(dir.file("p.map"), m3.num_vertices(), m4.num_vertices());
  EXPECT_EQ(T.size(), m3.num_vertices());
  std::filesystem::create_directories(dir.file("maps"));
  ASSERT_EQ(run(app("gfm-match") + " --dataset " + tiny_dataset() + " --split test --out-dir " + dir.file("maps") +
                    " --model " + a + "/model.gfm --no-zoomout --cache-dir " + cache + " -q",
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_TRUE(std::filesystem::exists(dir.file("maps/synth_003_synth_004.map")));
  // Batch mode is the single-pair tool applied to each pair.
  ASSERT_EQ(run(app("gfm-match") + " " + off + "synth_003.off " + off + "synth_004.off " + dir.file("q.map") +
                    " --model " + a + "/model.gfm --no-zoomout --cache-dir " + cache + " -q",
                dir),
            0);
  EXPECT_EQ(slurp(dir.file("q.map")), slurp(dir.file("maps/synth_003_synth_004.map")));
  // Batch names are shape names: a pair naming a folder is refused before any work, so no map
  // is written outside --out-dir; a name that is not in the dataset is found before any work too.
  std::filesystem::create_directories(dir.file("maps2/sub"));
  for (const char* line : {"synth_003 ../sub/synth_004\n", "synth_003 synth_004\nsynth_003 nobody\n"}) {
    dir.write("pairs.txt", line);
    EXPECT_EQ(run(app("gfm-match") + " --dataset " + tiny_dataset() + " --pairs " + dir.file("pairs.txt") +
                      " --out-dir " + dir.file("maps2/sub") + " --no-zoomout --cache-dir " + cache + " -q",
                  dir),
              2)
        << line;
    const std::string err = slurp(dir.file("stderr.txt"));
    EXPECT_TRUE(err.find("is not a shape name") != std::string::npos ||
                err.find("no mesh named 'nobody'") != std::string::npos)
        << err;
    EXPECT_TRUE(std::filesystem::is_empty(dir.file("maps2/sub"))) << line;
    EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.file("maps2")), {}), 1) << line;
  }

  // A source stored z-up (its y axis turned onto z): --source-up z turns it back before the
  // network, which gives the map of the y-up file; without it the network sees another shape.
  gfm::Mesh z3 = m3;
  z3.V = m3.V * gfm::rotation_to_y_up("z");  // V R: turn_up(.., "z") maps it back onto V
  gfm::write_mesh(dir.file("z003.off"), z3);
  const Eigen::VectorXi Ty = gfm::read_map(dir.file("q.map"));
  auto agreement = [&](const std::string& extra) {
    EXPECT_EQ(run(app("gfm-match") + " " + dir.file("z003.off") + " " + off + "synth_004.off " + dir.file("z.map") +
                      " --model " + a + "/model.gfm --no-zoomout --cache-dir " + cache + " -q" + extra,
                  dir),
              0)
        << slurp(dir.file("stderr.txt"));
    const Eigen::VectorXi Tz = gfm::read_map(dir.file("z.map"), m3.num_vertices(), m4.num_vertices());
    return static_cast<double>((Tz.array() == Ty.array()).count()) / static_cast<double>(Ty.size());
  };
  EXPECT_GE(agreement(" --source-up z"), 0.99);
  EXPECT_LT(agreement(""), 0.9);
  EXPECT_EQ(run(app("gfm-match") + " " + off + "synth_003.off " + off + "synth_004.off " + dir.file("z.map") +
                    " --model " + a + "/model.gfm --up w -q",
                dir),
            2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("up axis 'w'"), std::string::npos);

  // The last validation (after the last step, with the final weights) scores the map that
  // gfm-match --no-zoomout writes for the validation pair, synth_003 -> synth_004: its error
  // is gfm-eval's for that map, and not the other direction's.
  double val_error = -1;
  std::ifstream log_again(a + "/log.jsonl");
  for (std::string line; std::getline(log_again, line);) {
    const nlohmann::json j = nlohmann::json::parse(line);
    if (j.contains("val_error")) val_error = j["val_error"].get<double>();
  }
  ASSERT_GT(val_error, 0);
  auto score = [&](const std::string& maps) {
    EXPECT_EQ(run(app("gfm-eval") + " dataset --root " + tiny_dataset() + " --maps " + maps +
                      " --split test --cache-dir " + cache + " --json " + dir.file("eval.json") + " -q",
                  dir),
              0)
        << slurp(dir.file("stderr.txt"));
    return nlohmann::json::parse(slurp(dir.file("eval.json")))["mean_x100"].get<double>();
  };
  EXPECT_NEAR(score(dir.file("maps")), 100 * val_error, 1e-9 * 100 * val_error);
  std::filesystem::create_directories(dir.file("reverse"));
  ASSERT_EQ(run(app("gfm-match") + " " + off + "synth_004.off " + off + "synth_003.off " +
                    dir.file("reverse/synth_004_synth_003.map") + " --model " + a +
                    "/model.gfm --no-zoomout --cache-dir " + cache + " -q",
                dir),
            0);
  EXPECT_GT(std::abs(score(dir.file("reverse")) - 100 * val_error), 1e-6);

  // The model holds its batch norms' population statistics (over the training shapes), and
  // gfm-match --batch-norm population normalizes with them: another map, and a valid one.
  EXPECT_EQ(gfm::nn::load_model(a + "/model.gfm").constants.count("enc0/simple/bn/population"), 1u);
  std::filesystem::create_directories(dir.file("maps-population"));
  ASSERT_EQ(
      run(app("gfm-match") + " --dataset " + tiny_dataset() + " --split test --out-dir " + dir.file("maps-population") +
              " --model " + a + "/model.gfm --no-zoomout --batch-norm population --cache-dir " + cache + " -q",
          dir),
      0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_GT(score(dir.file("maps-population")), 0.0);
  EXPECT_NE(slurp(dir.file("maps-population/synth_003_synth_004.map")),
            slurp(dir.file("maps/synth_003_synth_004.map")));
  EXPECT_EQ(run(app("gfm-match") + " " + off + "synth_003.off " + off + "synth_004.off " + dir.file("o.map") +
                    " --batch-norm population --no-zoomout --cache-dir " + cache + " -q",
                dir),
            2);  // --batch-norm needs --model
  // A model without them (one from before they were stored) is refused for that, by name.
  gfm::nn::ModelFile old = gfm::nn::load_model(a + "/model.gfm");
  for (auto it = old.constants.begin(); it != old.constants.end();)
    it = it->first.find("/population") != std::string::npos ? old.constants.erase(it) : std::next(it);
  gfm::nn::save_model(dir.file("old.gfm"), old);
  EXPECT_EQ(
      run(app("gfm-match") + " " + off + "synth_003.off " + off + "synth_004.off " + dir.file("o.map") + " --model " +
              dir.file("old.gfm") + " --batch-norm population --no-zoomout --cache-dir " + cache + " -q",
          dir),
      2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find(dir.file("old.gfm") + ": model has no batch-norm population"),
            std::string::npos)
      << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(app("gfm-match") + " " + off + "synth_003.off " + off + "synth_004.off " + dir.file("o.map") +
                    " --model " + dir.file("old.gfm") + " --no-zoomout --cache-dir " + cache + " -q",
                dir),
            0);
  EXPECT_EQ(slurp(dir.file("o.map")), slurp(dir.file("maps/synth_003_synth_004.map")));
}

// --val-holdout takes the last N shapes of the training split out of training. A copy of the
// tiny dataset whose training split lists all five shapes (its test split is a sixth, a copy
// of synth_000 under another name) holds out synth_003 and synth_004: it trains on
// synth_000-002 and validates on (synth_003, synth_004), which is exactly the tiny dataset's
// training on split "train" with validation on split "test".
// The DiffusionNet backbone through the tools: training with dropout and scale jitter resumes
// bit for bit, the model file is version 2 and matches in both modes, and the options of the
// other backbone are refused by name.
TEST(TrainApp, DiffusionNetTrainsResumesExactlyAndMatches) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "gfm-train not built";
  TempDir dir;
  const std::string cache = dir.file("cache");
  const std::string args = app("gfm-train") + " --dataset " + tiny_dataset() + " --cache-dir " + cache +
                           " --backbone diffusionnet --input-features 8 --diffusion-eigs 16 --diffusion-width 8 "
                           "--diffusion-blocks 2 --out-features 8 --k 8 --batch-pairs 2 --scale-jitter 0.1 "
                           "--epochs 2 --checkpoint-every 2 --val-split test --val-pairs 1 --threads 2 -q --output ";
  const std::string a = dir.file("a"), b = dir.file("b");
  ASSERT_EQ(run(args + a, dir), 0) << slurp(dir.file("stderr.txt"));
  const gfm::nn::ModelFile m = gfm::nn::load_model(a + "/model.gfm");
  EXPECT_EQ(m.version, 2u);
  EXPECT_NE(m.config_json.find("\"backbone\":\"diffusionnet\""), std::string::npos) << m.config_json;
  ASSERT_EQ(run(args + b + " --stop-after 3", dir), 0) << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(args + b + " --resume", dir), 0) << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(weights(a + "/model.gfm"), weights(b + "/model.gfm"));
  // With another dropout the weights differ (the test can fail).
  ASSERT_EQ(run(args + dir.file("c") + " --dropout 0.2", dir), 0) << slurp(dir.file("stderr.txt"));
  EXPECT_NE(weights(a + "/model.gfm"), weights(dir.file("c") + "/model.gfm"));

  const std::string off = tiny_dataset() + "/off/";
  ASSERT_EQ(run(app("gfm-match") + " " + off + "synth_003.off " + off + "synth_004.off " + dir.file("p.map") +
                    " --model " + a + "/model.gfm --cache-dir " + cache + " -q",
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  std::filesystem::create_directories(dir.file("maps"));
  ASSERT_EQ(run(app("gfm-match") + " --dataset " + tiny_dataset() + " --split test --out-dir " + dir.file("maps") +
                    " --model " + a + "/model.gfm --cache-dir " + cache + " -q",
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(slurp(dir.file("maps/synth_003_synth_004.map")), slurp(dir.file("p.map")));
  EXPECT_EQ(run(app("gfm-match") + " " + off + "synth_003.off " + off + "synth_004.off " + dir.file("q.map") +
                    " --model " + a + "/model.gfm --batch-norm population --cache-dir " + cache + " -q",
                dir),
            2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("(diffusionnet) has no batch norm"), std::string::npos)
      << slurp(dir.file("stderr.txt"));

  // --extract features: a shape matched to itself without ZoomOut is the identity (each
  // vertex's own feature is its nearest, and DiffusionNet gives every vertex its own); the
  // batch mode writes the pair mode's map, with ZoomOut too; the log names the extraction; the
  // option needs a model.
  const auto extract = [&](const std::string& src, const std::string& out, const std::string& more) {
    return run(app("gfm-match") + " " + off + src + ".off " + off + "synth_004.off " + dir.file(out) + " --model " + a +
                   "/model.gfm --cache-dir " + cache + " --extract features" + more,
               dir);
  };
  ASSERT_EQ(extract("synth_004", "self.map", " --no-zoomout -q"), 0) << slurp(dir.file("stderr.txt"));
  const Eigen::VectorXi self = gfm::read_map(dir.file("self.map"));
  EXPECT_EQ(self, Eigen::VectorXi::LinSpaced(self.size(), 0, static_cast<int>(self.size()) - 1));
  ASSERT_EQ(extract("synth_003", "f.map", ""), 0) << slurp(dir.file("stderr.txt"));
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("feature point map"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
  std::filesystem::create_directories(dir.file("fmaps"));
  ASSERT_EQ(run(app("gfm-match") + " --dataset " + tiny_dataset() + " --split test --out-dir " + dir.file("fmaps") +
                    " --model " + a + "/model.gfm --cache-dir " + cache + " --extract features -q",
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(slurp(dir.file("fmaps/synth_003_synth_004.map")), slurp(dir.file("f.map")));

  EXPECT_NE(run(app("gfm-match") + " " + off + "synth_003.off " + off + "synth_004.off " + dir.file("g.map") +
                    " --extract features -q",
                dir),
            0);  // --extract needs --model
  EXPECT_FALSE(std::filesystem::exists(dir.file("g.map")));

  // Options of the other backbone, and a basis too small for the diffusion, are refused.
  EXPECT_EQ(run(args + dir.file("d") + " --widths 8,16", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("--widths is an option of the kpconv backbone"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(run(train_args(dir.file("e"), cache) + " --input hks", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("--input is an option of the diffusionnet backbone"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
  std::string big = args;
  big.replace(big.find("--diffusion-eigs 16"), 19, "--diffusion-eigs 150");
  EXPECT_EQ(run(big + dir.file("f"), dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("'k_store' must be at least model.k and model.diffusion_eigs (150)"),
            std::string::npos)
      << slurp(dir.file("stderr.txt"));
}

// --loss unsupervised on a copy of the dataset without corres/: no ground truth is read, the
// log gives each term, validation gives its loss only, the run resumes exactly and the model
// matches, adapted to a pair or not. The supervised loss on that copy is refused with the way out; the loss's weights
// go into the configuration, and a resumed run must keep them.
TEST(TrainApp, UnsupervisedTrainsWithoutGroundTruth) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "gfm-train not built";
  TempDir dir;
  const std::string root = dir.file("nogt");
  std::filesystem::create_directories(root);
  std::filesystem::copy(tiny_dataset() + "/off", root + "/off");
  std::filesystem::copy(tiny_dataset() + "/splits", root + "/splits");
  const std::string cache = dir.file("cache");
  const std::string base = app("gfm-train") + " --dataset " + root + " --cache-dir " + cache +
                           " --batch-pairs 2 --widths 8,16,32 --out-features 16 --k 8 --dl 0.08 --epochs 2 "
                           "--checkpoint-every 2 --val-split test --val-pairs 1 --threads 2 -q --output ";
  const std::string args = base.substr(0, base.size() - std::string(" --output ").size()) +
                           " --loss unsupervised --w-laplacian 1e-4 --output ";
  ASSERT_EQ(run(args + dir.file("a"), dir), 0) << slurp(dir.file("stderr.txt"));
  std::ifstream log(dir.file("a/log.jsonl"));
  int steps = 0, vals = 0;
  for (std::string line; std::getline(log, line);) {
    const nlohmann::json j = nlohmann::json::parse(line);
    if (j.contains("val_loss")) {
      ++vals;
      EXPECT_FALSE(j.contains("val_error")) << line;  // nothing to score the maps with
      continue;
    }
    ++steps;
    ASSERT_TRUE(j.contains("loss_terms")) << line;
    const nlohmann::json& t = j["loss_terms"];
    EXPECT_EQ(t.size(), 4u) << line;  // bijectivity, orthogonality, laplacian, coupling; no supervised term
    EXPECT_NEAR(j["loss"].get<double>(),
                t["bijectivity"].get<double>() + t["orthogonality"].get<double>() +
                    1e-4 * t["laplacian"].get<double>() + 10 * t["coupling"].get<double>(),
                1e-9 * j["loss"].get<double>());
  }
  EXPECT_EQ(steps, 6);
  EXPECT_EQ(vals, 2);
  const nlohmann::json cfg = nlohmann::json::parse(slurp(dir.file("a/config.json")));
  EXPECT_EQ(cfg["loss"]["supervised"].get<double>(), 0.0);
  EXPECT_EQ(cfg["loss"]["laplacian"].get<double>(), 1e-4);
  EXPECT_EQ(cfg["model"]["orient"].get<double>(), 1.0);  // turned on by --loss unsupervised
  // Resumed after 3 steps: the same weights.
  ASSERT_EQ(run(args + dir.file("b") + " --stop-after 3", dir), 0) << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(args + dir.file("b") + " --resume", dir), 0) << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(weights(dir.file("a/model.gfm")), weights(dir.file("b/model.gfm")));
  EXPECT_EQ(run(args + dir.file("b") + " --w-orthogonality 2 --resume", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("differs in /loss/orthogonality"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
  // The model matches a pair.
  const std::string off = root + "/off/";
  ASSERT_EQ(run(app("gfm-match") + " " + off + "synth_003.off " + off + "synth_004.off " + dir.file("p.map") +
                    " --model " + dir.file("a/model.gfm") + " --cache-dir " + cache + " -q",
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  // Adapted to the pair (--adapt): the unsupervised loss goes down, the maps are the same on a
  // second run and in batch mode, they differ from the unadapted model's, and the model file
  // is untouched.
  const std::string model_bytes = slurp(dir.file("a/model.gfm"));
  const std::string adapt = app("gfm-match") + " " + off + "synth_003.off " + off + "synth_004.off " + " --model " +
                            dir.file("a/model.gfm") + " --cache-dir " + cache +
                            " --adapt 4 --adapt-lr 1e-2 --threads 2 ";
  ASSERT_EQ(run(adapt + dir.file("q1.map"), dir), 0) << slurp(dir.file("stderr.txt"));
  const std::string said = slurp(dir.file("stderr.txt"));
  const size_t at = said.find("unsupervised loss ");
  ASSERT_NE(at, std::string::npos) << said;
  double before = 0, after = 0;
  ASSERT_EQ(std::sscanf(said.c_str() + at, "unsupervised loss %lf -> %lf", &before, &after), 2) << said;
  EXPECT_LT(after, before) << said;
  ASSERT_EQ(run(adapt + dir.file("q2.map") + " -q", dir), 0) << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(slurp(dir.file("q1.map")), slurp(dir.file("q2.map")));
  EXPECT_NE(slurp(dir.file("q1.map")), slurp(dir.file("p.map")));
  std::filesystem::create_directories(dir.file("adapted"));
  ASSERT_EQ(
      run(app("gfm-match") + " --dataset " + root + " --split test --out-dir " + dir.file("adapted") + " --model " +
              dir.file("a/model.gfm") + " --cache-dir " + cache + " --adapt 4 --adapt-lr 1e-2 --threads 2 -q",
          dir),
      0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(slurp(dir.file("adapted/synth_003_synth_004.map")), slurp(dir.file("q1.map")));
  EXPECT_EQ(slurp(dir.file("a/model.gfm")), model_bytes);
  EXPECT_NE(run(app("gfm-match") + " " + off + "synth_003.off " + off + "synth_004.off " + dir.file("r.map") +
                    " --adapt 4 -q",
                dir),
            0);  // --adapt needs --model
  // The stored population statistics belong to the weights before adaptation.
  EXPECT_EQ(run(adapt + dir.file("r.map") + " --batch-norm population -q", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("--batch-norm shape"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
  // Re-meshed copies need no ground truth either.
  ASSERT_EQ(run(args + dir.file("e") + " --remesh-copies 1", dir), 0) << slurp(dir.file("stderr.txt"));
  // A configuration file's orientation weight, 0 included, is kept by --loss unsupervised.
  {
    std::ofstream(dir.file("orient0.json")) << R"({"model": {"orient": 0}})";
    ASSERT_EQ(run(args + dir.file("f") + " --config " + dir.file("orient0.json") + " --print-config", dir), 0)
        << slurp(dir.file("stderr.txt"));
    EXPECT_EQ(nlohmann::json::parse(slurp(dir.file("stdout.txt")))["model"]["orient"].get<double>(), 0.0);
  }

  // The supervised loss needs corres/, and says how to do without.
  EXPECT_EQ(run(base + dir.file("c"), dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("has no ground truth"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("--loss unsupervised"), std::string::npos);
  // Every weight zero is refused.
  EXPECT_EQ(
      run(base + dir.file("d") + " --loss unsupervised --w-bijectivity 0 --w-orthogonality 0 --w-coupling 0", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("every term of the loss has weight 0"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
}

TEST(TrainApp, HoldoutValidatesOnShapesLeftOutOfTraining) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "gfm-train not built";
  namespace fs = std::filesystem;
  TempDir dir;
  const std::string cache = dir.file("cache");
  const std::string five = dir.file("five");
  fs::copy(tiny_dataset(), five, fs::copy_options::recursive);
  fs::copy_file(five + "/off/synth_000.off", five + "/off/other.off");
  fs::copy_file(five + "/corres/synth_000.vts", five + "/corres/other.vts");
  std::ofstream(five + "/splits/train.txt", std::ios::trunc)
      << "synth_000\nsynth_001\nsynth_002\nsynth_003\nsynth_004\n";
  std::ofstream(five + "/splits/test.txt", std::ios::trunc) << "other\n";
  const std::string common = " --epochs 2 --checkpoint-every 100 --val-pairs 1 --validate-every 1";
  std::string held = train_args(dir.file("h"), cache) + common + " --val-holdout 2";
  held.replace(held.find(tiny_dataset()), tiny_dataset().size(), five);
  ASSERT_EQ(run(held, dir), 0) << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(train_args(dir.file("s"), cache) + common + " --val-split test", dir), 0)
      << slurp(dir.file("stderr.txt"));
  auto val_errors = [](const std::string& run_dir) {
    std::vector<double> e;
    std::ifstream log(run_dir + "/log.jsonl");
    for (std::string line; std::getline(log, line);) {
      const nlohmann::json j = nlohmann::json::parse(line);
      if (j.contains("val_error")) e.push_back(j["val_error"].get<double>());
    }
    return e;
  };
  const std::vector<double> h = val_errors(dir.file("h")), t = val_errors(dir.file("s"));
  ASSERT_EQ(h.size(), 2u);
  EXPECT_EQ(h, t);
  EXPECT_EQ(weights(dir.file("h/model.gfm")), weights(dir.file("s/model.gfm")));
  // Held-out shapes that are test shapes (split "all" ends with the test split), too few
  // shapes left to train on, holding out without validating, and two ways at once: refused.
  const std::string cfg = dir.write("all.json", R"({"train_split": "all", "val_holdout": 2})");
  EXPECT_EQ(run(train_args(dir.file("x"), cache) + common + " --config " + cfg, dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("is in the test split"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(run(train_args(dir.file("x"), cache) + common + " --val-holdout 2", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("too few to hold 2 out"), std::string::npos);
  EXPECT_EQ(run(train_args(dir.file("x"), cache) + " --epochs 2 --val-holdout 2 --val-pairs 0", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("'val_pairs' is 0"), std::string::npos);
  EXPECT_EQ(run(train_args(dir.file("x"), cache) + common + " --val-holdout 2 --val-split test", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("give one"), std::string::npos);
}

// Scaling and noise move the shapes, which are then prepared again on several threads:
// the run still resumes bit for bit, and the augmentation changes what is learned.
TEST(TrainApp, AugmentedTrainingResumesExactly) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "gfm-train not built";
  TempDir dir;
  const std::string cache = dir.file("cache");
  const std::string a = dir.file("a"), b = dir.file("b"), plain = dir.file("plain");
  const std::string args = " --epochs 2 --checkpoint-every 2 --val-pairs 0";
  const std::string aug = " --scale-jitter 0.1 --noise 0.005";
  ASSERT_EQ(run(train_args(a, cache) + args + aug, dir), 0) << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(train_args(b, cache) + args + aug + " --stop-after 3", dir), 0) << slurp(dir.file("stderr.txt"));
  EXPECT_FALSE(std::filesystem::exists(b + "/model.gfm"));
  ASSERT_EQ(run(train_args(b, cache) + args + aug + " --resume", dir), 0) << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(weights(a + "/model.gfm"), weights(b + "/model.gfm"));
  ASSERT_EQ(run(train_args(plain, cache) + args, dir), 0) << slurp(dir.file("stderr.txt"));
  EXPECT_NE(weights(a + "/model.gfm"), weights(plain + "/model.gfm"));
}

// Re-meshed copies: made once per shape (3 training shapes, 2 copies each) into the cache,
// read back from it by the next run, which repeats the first run's weights when stopped and
// resumed; the copies change what is trained; a bad range is refused.
TEST(TrainApp, RemeshedCopiesAreCachedAndTrainingResumesExactly) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "gfm-train not built";
  TempDir dir;
  const std::string cache = dir.file("cache");
  const std::string a = dir.file("a"), b = dir.file("b"), plain = dir.file("plain");
  const std::string args = " --epochs 2 --checkpoint-every 2 --val-pairs 0 --remesh-copies 2";
  auto remeshings = [&] {
    int count = 0;
    for (const auto& e : std::filesystem::directory_iterator(cache))
      count += e.path().filename().string().rfind("remesh-", 0) == 0;
    return count;
  };
  ASSERT_EQ(run(train_args(a, cache) + args, dir), 0) << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(remeshings(), 6);
  const auto stamp = [&] {
    std::vector<std::filesystem::file_time_type> t;
    for (const auto& e : std::filesystem::directory_iterator(cache)) t.push_back(e.last_write_time());
    std::sort(t.begin(), t.end());
    return t;
  };
  const auto before = stamp();
  ASSERT_EQ(run(train_args(b, cache) + args + " --stop-after 3", dir), 0) << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(train_args(b, cache) + args + " --resume", dir), 0) << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(stamp(), before);  // every re-meshing and basis came from the cache
  EXPECT_EQ(weights(a + "/model.gfm"), weights(b + "/model.gfm"));
  EXPECT_EQ(nlohmann::json::parse(slurp(a + "/config.json"))["remesh_copies"], 2);
  // Without rotations (whose angles the copies' draws shift), the copies alone change the weights.
  const std::string still = dir.file("still");
  ASSERT_EQ(run(train_args(still, cache) + args + " --no-rotate", dir), 0) << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(train_args(plain, cache) + " --epochs 2 --val-pairs 0 --no-rotate", dir), 0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_NE(weights(still + "/model.gfm"), weights(plain + "/model.gfm"));
  // A checkpoint made with copies does not resume without them.
  ASSERT_EQ(run(train_args(dir.file("c"), cache) + args + " --stop-after 1", dir), 0);
  EXPECT_NE(run(train_args(dir.file("c"), cache) + " --epochs 2 --checkpoint-every 2 --val-pairs 0 --resume", dir), 0);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("remesh_copies"), std::string::npos) << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(run(train_args(dir.file("d"), cache) + args + " --remesh-edge-min 1.5 --remesh-edge-max 1.2", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("'remesh_edge_min' and 'remesh_edge_max'"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
}

TEST(TrainApp, ResumesExactlyAfterSigkill) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "gfm-train not built";
  TempDir dir;
  const std::string cache = dir.file("cache");
  const std::string a = dir.file("a"), b = dir.file("b");
  const std::string args = " --epochs 40 --checkpoint-every 1 --val-pairs 0";
  ASSERT_EQ(run(train_args(a, cache) + args, dir), 0) << slurp(dir.file("stderr.txt"));
  // Start the same run and kill it hard once some checkpoints exist.
  const std::string cmd = train_args(b, cache) + args;
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    execl("/bin/sh", "sh", "-c", ("exec " + cmd).c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  const auto t0 = std::chrono::steady_clock::now();
  bool killed = false;
  while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    std::ifstream log(b + "/log.jsonl");
    int lines = 0;
    for (std::string line; std::getline(log, line);) ++lines;
    if (lines >= 30) {
      kill(pid, SIGKILL);
      killed = true;
      break;
    }
  }
  int status = 0;
  waitpid(pid, &status, 0);
  if (!killed || !WIFSIGNALED(status)) GTEST_SKIP() << "the run ended before it could be killed";
  ASSERT_FALSE(std::filesystem::exists(b + "/model.gfm"));
  ASSERT_EQ(run(train_args(b, cache) + args + " --resume", dir), 0) << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(weights(a + "/model.gfm"), weights(b + "/model.gfm"));
}

TEST(TrainApp, StopsOnNonFiniteLossAndKeepsTheCheckpoint) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "gfm-train not built";
  TempDir dir;
  // A learning rate of 1e30 blows the weights up within a few steps.
  const int rc =
      run(train_args(dir.file("a"), dir.file("cache")) +
              " --epochs 20 --checkpoint-every 1 --val-pairs 0 --optimizer sgd --lr-start 1e30 --lr-end 1e30",
          dir);
  EXPECT_EQ(rc, 3) << slurp(dir.file("stderr.txt"));
  const std::string err = slurp(dir.file("stderr.txt"));
  EXPECT_NE(err.find("not finite"), std::string::npos) << err;
  ASSERT_TRUE(std::filesystem::exists(dir.file("a/checkpoint.gfm")));
  EXPECT_NO_THROW(gfm::nn::load_model(dir.file("a/checkpoint.gfm")));  // finite weights only
  EXPECT_FALSE(std::filesystem::exists(dir.file("a/model.gfm")));
}

// Training shapes whose ground truths differ in length are refused when they are loaded,
// before any step, with both shapes named (every pair's C_gt needs one length).
TEST(TrainApp, GroundTruthsOfDifferentLengthsAreRefusedAtLoading) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "gfm-train not built";
  TempDir dir;
  const std::string data = gfm::test::write_small_dataset(dir.file("d"), 5, 2);
  std::string first;
  std::getline(std::ifstream(data + "/splits/train.txt"), first);
  const std::string vts = data + "/corres/" + first + ".vts";
  std::string text = slurp(vts);
  text.erase(text.rfind('\n', text.size() - 2) + 1);  // the last line dropped
  std::ofstream(vts, std::ios::binary | std::ios::trunc) << text;
  const int rc =
      run(app("gfm-train") + " --dataset " + data + " --output " + dir.file("out") + " --cache-dir " +
              dir.file("cache") + " --batch-pairs 2 --widths 8,16,32 --out-features 16 --k 8 --dl 0.08 --threads 1",
          dir);
  const std::string err = slurp(dir.file("stderr.txt"));
  EXPECT_EQ(rc, 2) << err;
  EXPECT_NE(err.find("their ground truths have different lengths"), std::string::npos) << err;
  EXPECT_NE(err.find(first), std::string::npos) << err;
  EXPECT_NE(err.find(" lines; "), std::string::npos) << err;       // the two lengths
  EXPECT_EQ(err.find(" parameters, "), std::string::npos) << err;  // before the model is built
}

TEST(TrainApp, ConfigurationFilesAndErrors) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "gfm-train not built";
  TempDir dir;
  // --print-config shows the defaults merged with the file and the options.
  dir.write("c.json", R"({"epochs": 7, "model": {"k": 12}})");
  ASSERT_EQ(run(app("gfm-train") + " --config " + dir.file("c.json") + " --batch-pairs 3 --print-config", dir), 0);
  const std::string out = slurp(dir.file("stdout.txt"));
  EXPECT_NE(out.find("\"epochs\": 7"), std::string::npos) << out;
  EXPECT_NE(out.find("\"batch_pairs\": 3"), std::string::npos);
  EXPECT_NE(out.find("\"k\": 12"), std::string::npos);
  // An option overrides the file even when it sets the default value or an empty string.
  dir.write("v.json", R"({"epochs": 7, "val_split": "test", "seed": 5})");
  ASSERT_EQ(
      run(app("gfm-train") + " --config " + dir.file("v.json") + " --epochs 6 --val-split '' --print-config", dir), 0);
  const std::string over = slurp(dir.file("stdout.txt"));
  EXPECT_NE(over.find("\"epochs\": 6"), std::string::npos) << over;
  EXPECT_NE(over.find("\"val_split\": \"\""), std::string::npos) << over;
  EXPECT_NE(over.find("\"seed\": 5"), std::string::npos) << over;  // not given: the file's value
  // --rotate-all is written to the configuration, and refused beside --no-rotate.
  ASSERT_EQ(run(app("gfm-train") + " --rotate-all --print-config", dir), 0);
  EXPECT_NE(slurp(dir.file("stdout.txt")).find("\"rotate_all\": true"), std::string::npos);
  EXPECT_EQ(run(app("gfm-train") + " --rotate-all --no-rotate --print-config", dir), 2);
  // --help shows each option's default.
  ASSERT_EQ(run(app("gfm-train") + " --help", dir), 0);
  const std::string help = slurp(dir.file("stdout.txt"));
  for (const char* shown :
       {"--epochs INT:POSITIVE=6", "--lambda FLOAT:NONNEGATIVE=0.001", "--optimizer TEXT:{adam,sgd}=adam",
        "--ground-truth TEXT:{vts,identity}=vts", "--widths TEXT=32,64,128,256,512", "--seed UINT=1"})
    EXPECT_NE(help.find(shown), std::string::npos) << shown << " in\n" << help;
  // The named choices: the option's name overrides the file's, the file keeps the names, and a
  // name that is not a choice is refused by the option and by the file.
  dir.write("choices.json", R"({"optimizer": "sgd", "mass": "voronoi", "ground_truth": "identity"})");
  ASSERT_EQ(run(app("gfm-train") + " --config " + dir.file("choices.json") + " --optimizer adam --print-config", dir),
            0);
  const std::string chosen = slurp(dir.file("stdout.txt"));
  EXPECT_NE(chosen.find("\"optimizer\": \"adam\""), std::string::npos) << chosen;
  EXPECT_NE(chosen.find("\"mass\": \"voronoi\""), std::string::npos) << chosen;
  EXPECT_NE(chosen.find("\"ground_truth\": \"identity\""), std::string::npos) << chosen;
  EXPECT_EQ(run(app("gfm-train") + " --optimizer rmsprop --print-config", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("--optimizer: rmsprop not in {adam,sgd}"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
  dir.write("badchoice.json", R"({"optimizer": "rmsprop"})");
  EXPECT_EQ(run(app("gfm-train") + " --config " + dir.file("badchoice.json") + " --print-config", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find(R"(field 'optimizer' must be "adam" or "sgd")"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
  dir.write("bad.json", R"({"epoch": 7})");
  EXPECT_EQ(run(app("gfm-train") + " --config " + dir.file("bad.json") + " --print-config", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("unknown field 'epoch'"), std::string::npos);
  // Integers are not narrowed: a count too large for its field, or a fraction, is refused by name.
  for (const char* value : {"99999999999", "1.7"}) {
    dir.write("big.json", std::string(R"({"epochs": )") + value + "}");
    EXPECT_EQ(run(app("gfm-train") + " --config " + dir.file("big.json") + " --print-config", dir), 2) << value;
    EXPECT_NE(slurp(dir.file("stderr.txt")).find("'epochs' must be an integer"), std::string::npos)
        << slurp(dir.file("stderr.txt"));
  }
  EXPECT_EQ(run(app("gfm-train") + " --output " + dir.file("o"), dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("'dataset'"), std::string::npos);
  EXPECT_EQ(run(app("gfm-train") + " --dataset " + dir.path.string() + " --output " + dir.file("o"), dir), 2);
  EXPECT_EQ(run(app("gfm-train") + " --widths 8,x", dir), 2);
  // Errors that CLI11 finds (a missing file, a folder for a file, a value out of range) exit 2 too.
  EXPECT_EQ(run(app("gfm-train") + " --config " + dir.file("nope.json"), dir), 2);
  EXPECT_EQ(run(app("gfm-train") + " --config " + dir.path.string(), dir), 2);
  EXPECT_EQ(run(app("gfm-train") + " --epochs 0", dir), 2);
  EXPECT_EQ(run(app("gfm-eval") + " --help", dir), 0);
  // Resume without a checkpoint.
  EXPECT_EQ(run(train_args(dir.file("none"), dir.file("cache")) + " --resume", dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("no checkpoint"), std::string::npos);
  // A damaged model file for gfm-match.
  dir.write("broken.gfm", "GFMMODEL garbage");
  const std::string off = tiny_dataset() + "/off/";
  EXPECT_EQ(run(app("gfm-match") + " " + off + "synth_003.off " + off + "synth_004.off " + dir.file("p.map") +
                    " --model " + dir.file("broken.gfm") + " -q",
                dir),
            2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("broken.gfm"), std::string::npos);
}
