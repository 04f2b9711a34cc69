// The model file format on disk does not move: a version-1 file written by an earlier build
// of the toolkit (before its binary helpers were shared with the caches) still loads, and
// saving what it holds gives the same bytes back.
#include <gtest/gtest.h>

#include <string>

#include "gfm/nn/model_file.h"
#include "gfm/util/fileio.h"
#include "test_util.h"

namespace {

// The file, as hex: a two-tensor model with a constant and an Adam state (step 7).
const char* const kVersion1File =
    "47464d4d4f44454c01000000e402000000000000a71566d0d76d55467b0a2022666f726d6174223a202267666d2d6d6f"
    "64656c222c0a202276657273696f6e223a20312c0a20227363616c6172223a2022666c6f61743332222c0a2022636f6e"
    "666967223a207b0a2020226b223a20332c0a2020226e616d65223a202274696e79220a207d2c0a202274656e736f7273"
    "223a205b0a20207b0a202020226e616d65223a202277222c0a20202022726f7773223a20312c0a20202022636f6c7322"
    "3a20322c0a202020226f6666736574223a20300a20207d2c0a20207b0a202020226e616d65223a202262222c0a202020"
    "22726f7773223a20312c0a20202022636f6c73223a20312c0a202020226f6666736574223a20320a20207d0a205d2c0a"
    "202277656967687473223a207b0a2020226f6666736574223a20302c0a2020226279746573223a2031320a207d2c0a20"
    "22636f6e7374616e7473223a205b0a20207b0a202020226e616d65223a20226b70222c0a20202022726f7773223a2031"
    "2c0a20202022636f6c73223a20322c0a202020226474797065223a2022666c6f61743634222c0a202020226f66667365"
    "74223a2031322c0a202020226279746573223a2031360a20207d0a205d2c0a20226f7074696d697a6572223a207b0a20"
    "20226b696e64223a20226164616d222c0a20202273746570223a20372c0a202022617272617973223a205b0a2020207b"
    "0a20202020226e616d65223a20226d222c0a20202020226474797065223a2022666c6f61743332222c0a20202020226f"
    "6666736574223a2032382c0a20202020226279746573223a2031320a2020207d2c0a2020207b0a20202020226e616d65"
    "223a202276222c0a20202020226474797065223a2022666c6f61743634222c0a20202020226f6666736574223a203430"
    "2c0a20202020226279746573223a2032340a2020207d0a20205d0a207d2c0a20227061796c6f6164223a207b0a202022"
    "6279746573223a2036342c0a202022666e7631613634223a202261616639623161306438373335336434220a207d0a7d"
    "0000c03f000010c00000803d000000000000c03f00000000000008c00000003f000080be0000803f000000000000d03f"
    "0000000000000040000000000000f0bf";

std::string from_hex(const std::string& hex) {
  std::string out;
  for (std::size_t i = 0; i + 1 < hex.size(); i += 2)
    out.push_back(static_cast<char>(std::stoi(hex.substr(i, 2), nullptr, 16)));
  return out;
}

}  // namespace

TEST(ModelFileVersion1, AnEarlierFileLoadsAndSavesToTheSameBytes) {
  gfm::test::TempDir dir;
  const std::string bytes = from_hex(kVersion1File);
  ASSERT_EQ(bytes.size(), 832u);
  const std::string path = dir.write("v1.gfm", bytes);
  const gfm::nn::ModelFile m = gfm::nn::load_model(path);
  EXPECT_EQ(m.config_json, "{\"k\":3,\"name\":\"tiny\"}");
  ASSERT_EQ(m.tensors.size(), 2u);
  EXPECT_EQ(m.tensors[0].name, "w");
  EXPECT_EQ(m.tensors[0].cols, 2);
  EXPECT_EQ(m.tensors[1].name, "b");
  EXPECT_EQ(m.tensors[1].offset, 2u);
  EXPECT_EQ(m.weights, (std::vector<float>{1.5f, -2.25f, 0.0625f}));
  ASSERT_EQ(m.constants.count("kp"), 1u);
  EXPECT_EQ(m.constants.at("kp")(0, 0), 0.125);
  EXPECT_EQ(m.constants.at("kp")(0, 1), -3.0);
  ASSERT_TRUE(m.optimizer.has_value());
  EXPECT_EQ(m.optimizer->kind, "adam");
  EXPECT_EQ(m.optimizer->step, 7u);
  EXPECT_EQ(m.optimizer->f32.at("m"), (std::vector<float>{0.5f, -0.25f, 1.0f}));
  EXPECT_EQ(m.optimizer->f64.at("v"), (std::vector<double>{0.25, 2.0, -1.0}));

  const std::string again = dir.file("again.gfm");
  gfm::nn::save_model(again, m);
  EXPECT_EQ(gfm::read_file_bytes(again), bytes);
}
