// The learned pipeline has to earn its place: trained for well under a minute on a small
// upright synthetic family (gfm-synth --pose upright), its maps after ZoomOut must beat the
// automatic pipeline's (WKS + ZoomOut) on the family's test pairs by a clear margin, with no
// test pair flipped, for each of two training seeds. The whole path runs through the tools a
// user runs: gfm-synth, gfm-train, gfm-match (batch mode) and gfm-eval.
//
// A model that flips whole shapes (a test pair scoring 20 and more, as models trained on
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

class LearnedQuality : public ::testing::TestWithParam<int> {};

TEST_P(LearnedQuality, BeatsTheAutomaticPipelineAfterZoomOut) {
  if (!std::filesystem::exists(app("gfm-train"))) GTEST_SKIP() << "the tools are not built";
  TempDir dir;
  const std::string root = dir.file("family"), cache = " --cache-dir " + dir.file("cache");
  // 16 shapes of about 1000 vertices, 12 for training (132 ordered pairs) and 4 for testing
  // (6 pairs), bent and twisted more than gfm-synth's defaults: enough for the intrinsic
  // descriptors to confuse the two ends and sides of some pairs (the automatic pipeline
  // without its orientation term scores 14.6 with ZoomOut, its worst pair 24), which the
  // learned features, seeing the upright coordinates, tell apart (4.0-4.2, worst pair 5.3-6.1,
  // measured in native and GCC x86-64-v2 builds). The reference is that intrinsic pipeline (--orient 0);
  // with the orientation term the automatic pipeline scores 5.6 here.
  ASSERT_EQ(
      run(app("gfm-synth") + " " + root + " --shapes 16 --test 4 --pose upright --bend 1.5 --twist 1.2 --seed 1 -q",
          dir),
      0)
      << slurp(dir.file("stderr.txt"));
  // 12 epochs of 33 steps, one thread (so that two of these tests share the cores).
  ASSERT_EQ(run(app("gfm-train") + " --dataset " + root + " --output " + dir.file("run") + cache +
                    " --epochs 12 --val-pairs 0 --threads 1 -q --seed " + std::to_string(GetParam()),
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  std::filesystem::create_directories(dir.file("learned"));
  std::filesystem::create_directories(dir.file("automatic"));
  ASSERT_EQ(run(app("gfm-match") + " --dataset " + root + " --split test --out-dir " + dir.file("learned") +
                    " --model " + dir.file("run/model.gfm") + cache + " --threads 1 -q",
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  ASSERT_EQ(run(app("gfm-match") + " --dataset " + root + " --split test --out-dir " + dir.file("automatic") + cache +
                    " --orient 0 --threads 1 -q",
                dir),
            0)
      << slurp(dir.file("stderr.txt"));
  const Scores learned = score(dir, root, dir.file("learned")), automatic = score(dir, root, dir.file("automatic"));
  RecordProperty("learned_zoomout_x100", std::to_string(learned.mean));
  RecordProperty("automatic_zoomout_x100", std::to_string(automatic.mean));
  EXPECT_LT(learned.mean, 0.6 * automatic.mean) << "learned " << learned.mean << ", automatic " << automatic.mean;
  EXPECT_LT(learned.worst, 10.0) << "a test pair is flipped (mean " << learned.mean << ")";
}

INSTANTIATE_TEST_SUITE_P(TwoSeeds, LearnedQuality, ::testing::Values(1, 2),
                         [](const ::testing::TestParamInfo<int>& i) { return "seed" + std::to_string(i.param); });

}  // namespace
