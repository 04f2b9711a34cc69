// The learned pipeline has to earn its place: trained for well under a minute on a small
// synthetic family, its maps after ZoomOut must beat the automatic pipeline's (WKS + ZoomOut)
// on the family's test pairs, with no test pair flipped, for each of two training seeds:
//   - KPConv on an upright family (gfm-synth --pose upright), by a clear margin;
//   - DiffusionNet on WKS on a family in random 3D rotations (--pose any), the case that
//     breaks a model reading coordinates.
// The whole path runs through the tools a user runs: gfm-synth, gfm-train, gfm-match (batch
// mode) and gfm-eval.
//
// A model that flips whole shapes (a test pair scoring 20 and more, as KPConv models trained on
// shapes in arbitrary 3D poses did) or that learned nothing fails here on any CPU.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "test_util.h"

using gfm::test::app;
using gfm::test::run;
using gfm::test::slurp;
using gfm::test::TempDir;

namespace {

struct Scores {
  double mean = 0;   // mean geodesic error x100 over the test pairs
  double worst = 0;  // of the worst pair
};

Scores score(const TempDir& dir, const std::string& root, const std::string& maps) {
  const std::string json = dir.file("eval.json");
  EXPECT_EQ(run(app("gfm-eval") + " dataset --root " + root + " --maps " + maps +
                    " --split test --threads 1 -q --cache-dir " + dir.file("cache") + " --json " + json,
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  const nlohmann::json j = nlohmann::json::parse(slurp(json));
  Scores s;
  s.mean = j["mean_x100"].get<double>();
  for (const auto& p : j["pairs"]) s.worst = std::max(s.worst, p["mean_x100"].get<double>());
  return s;
}

// The scores of a model trained on a new family and of the automatic pipeline on its test pairs.
struct Comparison {
  Scores learned, automatic;
};

// without_ground_truth: training reads a copy of the family without corres/ (matching and
// scoring read the family itself).
Comparison train_and_compare(const TempDir& dir, const std::string& synth, const std::string& train,
                             const std::string& automatic_options, bool without_ground_truth = false) {
  const std::string root = dir.file("family"), cache = " --cache-dir " + dir.file("cache");
  EXPECT_EQ(run(app("gfm-synth") + " " + root + " " + synth + " -q", dir), 0) << slurp(dir.file("stderr.txt"));
  if (::testing::Test::HasFailure()) return {};  // a later step would only repeat the first failure
  std::string train_root = root;
  if (without_ground_truth) {
    train_root = dir.file("family-without-corres");
    std::filesystem::create_directories(train_root);
    std::filesystem::copy(root + "/off", train_root + "/off");
    std::filesystem::copy(root + "/splits", train_root + "/splits");
  }
  EXPECT_EQ(run(app("gfm-train") + " --dataset " + train_root + " --output " + dir.file("run") + cache + " " + train +
                    " --val-pairs 0 --threads 1 -q",
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  if (::testing::Test::HasFailure()) return {};
  std::filesystem::create_directories(dir.file("learned"));
  std::filesystem::create_directories(dir.file("automatic"));
  EXPECT_EQ(run(app("gfm-match") + " --dataset " + root + " --split test --out-dir " + dir.file("learned") +
                    " --model " + dir.file("run/model.gfm") + cache + " --threads 1 -q",
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(run(app("gfm-match") + " --dataset " + root + " --split test --out-dir " + dir.file("automatic") + cache +
                    " " + automatic_options + " --threads 1 -q",
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  if (::testing::Test::HasFailure()) return {};
  return {score(dir, root, dir.file("learned")), score(dir, root, dir.file("automatic"))};
}

// The learned model's maps beat the automatic pipeline's by the given ratio of their mean, and
// no test pair is flipped (scores recorded for the test report).
void expect_ahead(const Comparison& c, double ratio) {
  if (::testing::Test::HasFailure()) return;
  ::testing::Test::RecordProperty("learned_zoomout_x100", std::to_string(c.learned.mean));
  ::testing::Test::RecordProperty("automatic_zoomout_x100", std::to_string(c.automatic.mean));
  EXPECT_LT(c.learned.mean, ratio * c.automatic.mean)
      << "learned " << c.learned.mean << ", automatic " << c.automatic.mean;
  EXPECT_LT(c.learned.worst, 10.0) << "a test pair is flipped (mean " << c.learned.mean << ")";
}

class LearnedQuality : public ::testing::TestWithParam<int> {};

TEST_P(LearnedQuality, BeatsTheAutomaticPipelineAfterZoomOut) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "the tools are not built";
  TempDir dir;
  // 16 shapes of about 1000 vertices, 12 for training (132 ordered pairs) and 4 for testing
  // (6 pairs), bent and twisted more than gfm-synth's defaults: enough for the intrinsic
  // descriptors to confuse the two ends and sides of some pairs (the automatic pipeline
  // without its orientation term scores 14.6 with ZoomOut, its worst pair 24), which the
  // learned features, seeing the upright coordinates, tell apart (4.0-4.2, worst pair 5.3-6.1,
  // measured in native and GCC x86-64-v2 builds). The reference is that intrinsic pipeline (--orient 0);
  // with the orientation term the automatic pipeline scores 5.6 here.
  // 12 epochs of 33 steps, one thread (so that two of these tests share the cores).
  const Comparison c = train_and_compare(dir, "--shapes 16 --test 4 --pose upright --bend 1.5 --twist 1.2 --seed 1",
                                         "--epochs 12 --seed " + std::to_string(GetParam()), "--orient 0");
  expect_ahead(c, 0.6);
}

// The same family's shapes in random 3D rotations. Nothing tells the model which way is up:
// DiffusionNet on WKS does not need to know. Against the automatic pipeline with its
// orientation term, which tells left from right (5.6 here, worst pair 8.5), a small network
// (32 channels, 32 WKS energies; 35 s on one thread) scored 4.2, worst pair 5.8 (seed 1).
TEST_P(LearnedQuality, DiffusionNetMatchesShapesInAnyRotation) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "the tools are not built";
  TempDir dir;
  const Comparison c =
      train_and_compare(dir, "--shapes 16 --test 4 --pose any --bend 1.5 --twist 1.2 --seed 1",
                        "--backbone diffusionnet --diffusion-width 32 --input-features 32 --epochs 12 --seed " +
                            std::to_string(GetParam()),
                        "");
  expect_ahead(c, 0.9);
}

// The same rotated family, trained without any ground truth (--loss unsupervised on a copy
// without corres/): the coupling of each map with the features' soft point map, bijectivity
// and orthogonality, with the layer's orientation term, which the loss turns on. A network of
// the size above (6 epochs, 200 samples per shape; 45 s on one thread) scored 4.44 and
// (seed 2) 4.61, worst pairs 5.4 and 5.8, against the automatic pipeline's 5.6; trained with the ground truth it
// scores 4.4 (12 epochs).
TEST_P(LearnedQuality, UnsupervisedDiffusionNetBeatsTheAutomaticPipelineWithoutGroundTruth) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "the tools are not built";
  TempDir dir;
  const Comparison c =
      train_and_compare(dir, "--shapes 16 --test 4 --pose any --bend 1.5 --twist 1.2 --seed 1",
                        "--backbone diffusionnet --diffusion-width 32 --input-features 32 --loss unsupervised "
                        "--epochs 6 --seed " +
                            std::to_string(GetParam()),
                        "", true);
  expect_ahead(c, 0.9);
}

// Adapting to the pair (gfm-match --adapt, docs/method.md "Adapting to the pair") mends a
// model stopped after 8 steps of supervised training on the rotated family: one test pair is
// flipped without it (52-54 after ZoomOut, over training seeds 1-3) and the test pairs score
// 12.8-13.4 after ZoomOut and 13.6-16.5 without; after 20 steps at learning rate 1e-3 on each
// pair's unsupervised loss, 5.2-5.5 (worst pair 6.0-8.9) and 9.5-10.5.
TEST_P(LearnedQuality, AdaptationMendsAnUnderTrainedModel) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "the tools are not built";
  TempDir dir;
  const std::string root = dir.file("family"), cache = " --cache-dir " + dir.file("cache");
  ASSERT_EQ(
      run(app("gfm-synth") + " " + root + " --shapes 16 --test 4 --pose any --bend 1.5 --twist 1.2 --seed 1 -q", dir),
      0)
      << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(app("gfm-train") + " --dataset " + root + " --output " + dir.file("run") + cache +
                    " --backbone diffusionnet --diffusion-width 32 --input-features 32 --epochs 1 --stop-after 8"
                    " --val-pairs 0 --threads 1 -q --seed " +
                    std::to_string(GetParam()),
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  // The stopped run leaves its checkpoint, which gfm-match reads as a model.
  auto matched = [&](int steps, bool zoomout) {
    const std::string maps = dir.file("adapt" + std::to_string(steps) + (zoomout ? "-zoomout" : "-plain"));
    std::filesystem::create_directories(maps);
    EXPECT_EQ(run(app("gfm-match") + " --dataset " + root + " --split test --out-dir " + maps + " --model " +
                      dir.file("run/checkpoint.gfm") + cache + " --adapt " + std::to_string(steps) +
                      " --adapt-lr 1e-3 --threads 1 -q" + (zoomout ? "" : " --no-zoomout"),
                  dir),
              0)
        << slurp(dir.file("stderr.txt"));
    return score(dir, root, maps);
  };
  const Scores before = matched(0, true), after = matched(20, true);
  const Scores before_plain = matched(0, false), after_plain = matched(20, false);
  if (HasFailure()) return;
  RecordProperty("unadapted_zoomout_x100", std::to_string(before.mean));
  RecordProperty("adapted_zoomout_x100", std::to_string(after.mean));
  EXPECT_LT(after.mean, 0.6 * before.mean) << "adapted " << after.mean << ", unadapted " << before.mean;
  EXPECT_LT(after.worst, 10.0) << "an adapted test pair is flipped (mean " << after.mean << ")";
  EXPECT_LT(after_plain.mean, 0.9 * before_plain.mean)
      << "without ZoomOut: adapted " << after_plain.mean << ", unadapted " << before_plain.mean;
}

INSTANTIATE_TEST_SUITE_P(TwoSeeds, LearnedQuality, ::testing::Values(1, 2),
                         [](const ::testing::TestParamInfo<int>& i) { return "seed" + std::to_string(i.param); });

}  // namespace
