// The training configuration's named choices (ground truth, mass matrix, optimizer): enums in
// the library, the same strings in the JSON files as before, and errors that name the field
// and the allowed values; the rotations of --rotate-all.
#include "gfm/train/augment.h"
#include "gfm/train/config.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <nlohmann/json.hpp>
#include <random>
#include <string>

#include "gfm/spectral/laplacian.h"
#include "gfm/util/error.h"

using namespace gfm;

namespace {

// The message of the InputError that reading `json` throws ("" if none).
std::string read_error(const std::string& json) {
  try {
    (void)train_config_from_json(json, "c.json");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(TrainConfigChoices, NamesRoundTrip) {
  for (MassType t : {MassType::Lumped, MassType::MixedVoronoi}) EXPECT_EQ(mass_type_from_string(to_string(t)), t);
  for (GroundTruthType t : {GroundTruthType::Vts, GroundTruthType::Identity})
    EXPECT_EQ(ground_truth_type_from_string(to_string(t)), t);
  for (OptimizerType t : {OptimizerType::Adam, OptimizerType::Sgd})
    EXPECT_EQ(optimizer_type_from_string(to_string(t)), t);
  EXPECT_STREQ(to_string(MassType::Lumped), "lumped");
  EXPECT_STREQ(to_string(MassType::MixedVoronoi), "voronoi");
  EXPECT_STREQ(to_string(GroundTruthType::Vts), "vts");
  EXPECT_STREQ(to_string(GroundTruthType::Identity), "identity");
  EXPECT_STREQ(to_string(OptimizerType::Adam), "adam");
  EXPECT_STREQ(to_string(OptimizerType::Sgd), "sgd");
  EXPECT_EQ(enum_names<OptimizerType>(), (std::vector<std::string>{"adam", "sgd"}));
  EXPECT_EQ(enum_name_list<MassType>("\""), "\"lumped\" or \"voronoi\"");
  try {
    (void)optimizer_type_from_string("rmsprop");
    ADD_FAILURE() << "no error for an unknown optimizer";
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "unknown optimizer 'rmsprop' (expected adam or sgd)");
  }
  EXPECT_THROW((void)mass_type_from_string("Lumped"), InputError);
  EXPECT_THROW((void)ground_truth_type_from_string(""), InputError);
}

TEST(TrainConfigChoices, FilesHoldTheSameStrings) {
  const nlohmann::json defaults = nlohmann::json::parse(train_config_to_json(TrainConfig()));
  EXPECT_EQ(defaults["ground_truth"], "vts");
  EXPECT_EQ(defaults["mass"], "lumped");
  EXPECT_EQ(defaults["optimizer"], "adam");
  EXPECT_EQ(defaults["batch_norm"], "batch");
  TrainConfig c;
  c.ground_truth = GroundTruthType::Identity;
  c.mass = MassType::MixedVoronoi;
  c.optimizer = OptimizerType::Sgd;
  c.batch_norm = BatchNormScope::Rank;
  const std::string text = train_config_to_json(c);
  const nlohmann::json j = nlohmann::json::parse(text);
  EXPECT_EQ(j["ground_truth"], "identity");
  EXPECT_EQ(j["mass"], "voronoi");
  EXPECT_EQ(j["optimizer"], "sgd");
  EXPECT_EQ(j["batch_norm"], "rank");
  const TrainConfig back = train_config_from_json(text, "c.json");
  EXPECT_EQ(back.ground_truth, GroundTruthType::Identity);
  EXPECT_EQ(back.mass, MassType::MixedVoronoi);
  EXPECT_EQ(back.optimizer, OptimizerType::Sgd);
  EXPECT_EQ(back.batch_norm, BatchNormScope::Rank);
  EXPECT_EQ(train_config_to_json(back), text);
  // A file of an earlier build, with the strings it wrote.
  const TrainConfig old =
      train_config_from_json(R"({"ground_truth": "vts", "mass": "lumped", "optimizer": "adam"})", "old.json");
  EXPECT_EQ(old.ground_truth, GroundTruthType::Vts);
  EXPECT_EQ(old.mass, MassType::Lumped);
  EXPECT_EQ(old.optimizer, OptimizerType::Adam);
}

TEST(TrainConfigChoices, BadValuesNameTheFieldAndTheChoices) {
  EXPECT_EQ(read_error(R"({"optimizer": "rmsprop"})"),
            R"(c.json: field 'optimizer' must be "adam" or "sgd" (got "rmsprop"))");
  EXPECT_EQ(read_error(R"({"mass": "mixed-voronoi"})"),
            R"(c.json: field 'mass' must be "lumped" or "voronoi" (got "mixed-voronoi"))");
  EXPECT_EQ(read_error(R"({"mass": 3})"), R"(c.json: field 'mass' must be "lumped" or "voronoi" (got 3))");
  EXPECT_EQ(read_error(R"({"ground_truth": "Identity"})"),
            R"(c.json: field 'ground_truth' must be "vts" or "identity" (got "Identity"))");
  EXPECT_EQ(read_error(R"({"ground_truth": null})"),
            R"(c.json: field 'ground_truth' must be "vts" or "identity" (got null))");
}

// The loss's weights: absent from a supervised run's configuration (which reads as before the
// other terms), written as an object otherwise, read back, and checked.
TEST(TrainConfigLoss, WrittenWhenNotTheSupervisedLossAndChecked) {
  TrainConfig c;
  EXPECT_FALSE(nlohmann::json::parse(train_config_to_json(c)).contains("loss"));
  c.loss = nn::LossWeights::unsupervised();
  c.loss.laplacian = 1e-3;
  const nlohmann::json j = nlohmann::json::parse(train_config_to_json(c));
  ASSERT_TRUE(j.contains("loss"));
  EXPECT_EQ(j["loss"]["supervised"].get<double>(), 0.0);
  EXPECT_EQ(j["loss"]["laplacian"].get<double>(), 1e-3);
  EXPECT_TRUE(train_config_from_json(j.dump(), "c.json").loss == c.loss);
  // A partial object keeps the other defaults (the supervised weight 1).
  const TrainConfig partial = train_config_from_json(R"({"loss": {"bijectivity": 2}})", "c.json");
  EXPECT_EQ(partial.loss.supervised, 1.0);
  EXPECT_EQ(partial.loss.bijectivity, 2.0);
  EXPECT_NE(read_error(R"({"loss": {"bijection": 1}})").find("unknown field 'loss.bijection'"), std::string::npos);
  EXPECT_NE(read_error(R"({"loss": 1})").find("'loss' must be an object"), std::string::npos);
  EXPECT_NE(read_error(R"({"loss": {"orthogonality": "x"}})").find("orthogonality"), std::string::npos);
  TrainConfig bad;
  bad.dataset = "d", bad.output = "o";
  bad.loss.bijectivity = -1;
  EXPECT_THROW(validate_train_config(bad, "c.json"), InputError);
  bad.loss = nn::LossWeights();
  bad.loss.supervised = 0;
  EXPECT_THROW(validate_train_config(bad, "c.json"), InputError);
  bad.loss.orthogonality = 1;
  EXPECT_NO_THROW(validate_train_config(bad, "c.json"));
  // A negative weight is named; fewer coupling samples than basis functions are refused.
  bad.loss.laplacian = -2;
  try {
    validate_train_config(bad, "c.json");
    ADD_FAILURE() << "a negative weight passed";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("'loss.laplacian' must be >= 0"), std::string::npos) << e.what();
  }
  bad.loss.laplacian = 0;
  bad.loss.coupling = 1;
  bad.loss.coupling_samples = bad.model.k - 1;
  EXPECT_THROW(validate_train_config(bad, "c.json"), InputError);
  bad.loss.coupling_samples = bad.model.k;
  EXPECT_NO_THROW(validate_train_config(bad, "c.json"));
}

// Shoemake's rotations from uniform numbers are rotations, and uniform over them: under the
// Haar measure on SO(3) every entry has mean 0 and mean square 1/3, and the trace has mean 0
// and mean square 1 (the angle's density is (1 - cos t) / pi). Rotations about one axis, or
// Euler angles drawn uniformly, miss these moments.
TEST(RotateAll, ShoemakeRotationsAreUniform) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const int n = 40000;
  Eigen::Matrix3d mean = Eigen::Matrix3d::Zero(), mean_sq = Eigen::Matrix3d::Zero();
  double trace = 0, trace_sq = 0;
  for (int i = 0; i < n; ++i) {
    const double u1 = u(rng), u2 = u(rng), u3 = u(rng);
    const Eigen::Matrix3d R = rotation_from_uniforms(u1, u2, u3);
    ASSERT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    ASSERT_NEAR(R.determinant(), 1.0, 1e-12);
    mean += R / n;
    mean_sq += R.cwiseAbs2() / n;
    trace += R.trace() / n;
    trace_sq += R.trace() * R.trace() / n;
  }
  // Standard errors: sqrt(1/3 / n) = 0.0029 for an entry's mean, sqrt((1/5 - 1/9) / n) =
  // 0.0015 for its mean square, 0.005 and 0.007 for the trace's moments; about 5 of them.
  EXPECT_LT(mean.cwiseAbs().maxCoeff(), 0.015) << mean;
  EXPECT_LT((mean_sq.array() - 1.0 / 3.0).abs().maxCoeff(), 0.008) << mean_sq;
  EXPECT_NEAR(trace, 0.0, 0.025);
  EXPECT_NEAR(trace_sq, 1.0, 0.035);
}
