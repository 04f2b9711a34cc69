// The training configuration's named choices (ground truth, mass matrix, optimizer): enums in
// the library, the same strings in the JSON files as before, and errors that name the field
// and the allowed values.
#include "gfm/nn/trainer.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

#include "gfm/spectral/laplacian.h"
#include "gfm/util/error.h"

using namespace gfm;
using nn::GroundTruthType;
using nn::OptimizerType;
using nn::TrainConfig;

namespace {

// The message of the InputError that reading `json` throws ("" if none).
std::string read_error(const std::string& json) {
  try {
    (void)nn::train_config_from_json(json, "c.json");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(TrainConfigChoices, NamesRoundTrip) {
  for (MassType t : {MassType::Lumped, MassType::MixedVoronoi}) EXPECT_EQ(mass_type_from_string(to_string(t)), t);
  for (GroundTruthType t : {GroundTruthType::Vts, GroundTruthType::Identity})
    EXPECT_EQ(nn::ground_truth_type_from_string(nn::to_string(t)), t);
  for (OptimizerType t : {OptimizerType::Adam, OptimizerType::Sgd})
    EXPECT_EQ(nn::optimizer_type_from_string(nn::to_string(t)), t);
  EXPECT_STREQ(to_string(MassType::Lumped), "lumped");
  EXPECT_STREQ(to_string(MassType::MixedVoronoi), "voronoi");
  EXPECT_STREQ(nn::to_string(GroundTruthType::Vts), "vts");
  EXPECT_STREQ(nn::to_string(GroundTruthType::Identity), "identity");
  EXPECT_STREQ(nn::to_string(OptimizerType::Adam), "adam");
  EXPECT_STREQ(nn::to_string(OptimizerType::Sgd), "sgd");
  EXPECT_EQ(enum_names<OptimizerType>(), (std::vector<std::string>{"adam", "sgd"}));
  EXPECT_EQ(enum_name_list<MassType>("\""), "\"lumped\" or \"voronoi\"");
  try {
    (void)nn::optimizer_type_from_string("rmsprop");
    ADD_FAILURE() << "no error for an unknown optimizer";
  } catch (const InputError& e) {
    EXPECT_STREQ(e.what(), "unknown optimizer 'rmsprop' (expected adam or sgd)");
  }
  EXPECT_THROW((void)mass_type_from_string("Lumped"), InputError);
  EXPECT_THROW((void)nn::ground_truth_type_from_string(""), InputError);
}

TEST(TrainConfigChoices, FilesHoldTheSameStrings) {
  const nlohmann::json defaults = nlohmann::json::parse(nn::train_config_to_json(TrainConfig()));
  EXPECT_EQ(defaults["ground_truth"], "vts");
  EXPECT_EQ(defaults["mass"], "lumped");
  EXPECT_EQ(defaults["optimizer"], "adam");
  TrainConfig c;
  c.ground_truth = GroundTruthType::Identity;
  c.mass = MassType::MixedVoronoi;
  c.optimizer = OptimizerType::Sgd;
  const std::string text = nn::train_config_to_json(c);
  const nlohmann::json j = nlohmann::json::parse(text);
  EXPECT_EQ(j["ground_truth"], "identity");
  EXPECT_EQ(j["mass"], "voronoi");
  EXPECT_EQ(j["optimizer"], "sgd");
  const TrainConfig back = nn::train_config_from_json(text, "c.json");
  EXPECT_EQ(back.ground_truth, GroundTruthType::Identity);
  EXPECT_EQ(back.mass, MassType::MixedVoronoi);
  EXPECT_EQ(back.optimizer, OptimizerType::Sgd);
  EXPECT_EQ(nn::train_config_to_json(back), text);
  // A file of an earlier build, with the strings it wrote.
  const TrainConfig old =
      nn::train_config_from_json(R"({"ground_truth": "vts", "mass": "lumped", "optimizer": "adam"})", "old.json");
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
