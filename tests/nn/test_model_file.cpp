#include "gfm/nn/model_file.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "gfm/nn/optim.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"
#include "test_util.h"

namespace {

using gfm::InputError;
using gfm::nn::Init;
using gfm::nn::ModelFile;
using gfm::nn::OptimizerState;
using gfm::nn::ParamLayout;
using nlohmann::json;

ParamLayout small_layout() {
  ParamLayout l;
  l.add("block0/W", 4, 3, Init::KaimingUniform);
  l.add("block0/bn/scale", 1, 3, Init::One);
  l.add("block0/bn/shift", 1, 3, Init::Zero);
  l.add("head/W", 3, 2, Init::KaimingUniform);
  return l;
}

// A model with awkward values (negative zero, subnormals, extremes), two constants, a
// nested config and, optionally, an optimizer state with arrays of both scalar types.
ModelFile sample_model(bool with_optimizer) {
  const ParamLayout layout = small_layout();
  std::vector<float> w(layout.size());
  std::mt19937_64 rng(7);
  gfm::nn::init_params(layout, w.data(), rng);
  w[1] = -0.0f;
  w[2] = std::numeric_limits<float>::denorm_min();
  w[3] = std::numeric_limits<float>::max();
  w[4] = -std::numeric_limits<float>::min();
  ModelFile m =
      gfm::nn::make_model_file(layout, w.data(), R"({"arch":{"layers":[64,128],"radius":0.05},"name":"test"})");
  Eigen::MatrixXd kp(15, 3);
  for (Eigen::Index i = 0; i < kp.rows(); ++i)
    for (Eigen::Index j = 0; j < kp.cols(); ++j)
      kp(i, j) = std::sin(1.0 + 3.0 * static_cast<double>(i) + static_cast<double>(j)) / 3.0;
  kp(0, 0) = std::numeric_limits<double>::denorm_min();
  m.constants["block0/kernel_points"] = kp;
  m.constants["scalar"] = Eigen::MatrixXd::Constant(1, 1, 3.141592653589793);
  if (with_optimizer) {
    OptimizerState s;
    s.kind = "adam";
    s.step = (std::uint64_t(1) << 40) + 3;
    s.f32["m"] = std::vector<float>(layout.size(), 0.25f);
    s.f32["v"] = w;
    s.f64["extra"] = {1.0 / 3.0, -2e-300, 0.0};
    m.optimizer = s;
  }
  return m;
}

void expect_same(const ModelFile& a, const ModelFile& b) {
  EXPECT_EQ(a.config_json, b.config_json);
  ASSERT_EQ(a.tensors.size(), b.tensors.size());
  for (std::size_t i = 0; i < a.tensors.size(); ++i) {
    EXPECT_EQ(a.tensors[i].name, b.tensors[i].name);
    EXPECT_EQ(a.tensors[i].rows, b.tensors[i].rows);
    EXPECT_EQ(a.tensors[i].cols, b.tensors[i].cols);
    EXPECT_EQ(a.tensors[i].offset, b.tensors[i].offset);
  }
  ASSERT_EQ(a.weights.size(), b.weights.size());
  EXPECT_EQ(0, std::memcmp(a.weights.data(), b.weights.data(), a.weights.size() * sizeof(float)));
  ASSERT_EQ(a.constants.size(), b.constants.size());
  for (const auto& [name, c] : a.constants) {
    ASSERT_EQ(b.constants.count(name), 1u) << name;
    const Eigen::MatrixXd& d = b.constants.at(name);
    ASSERT_EQ(c.rows(), d.rows());
    ASSERT_EQ(c.cols(), d.cols());
    EXPECT_EQ(0, std::memcmp(c.data(), d.data(), static_cast<std::size_t>(c.size()) * sizeof(double))) << name;
  }
  ASSERT_EQ(a.optimizer.has_value(), b.optimizer.has_value());
  if (a.optimizer) {
    EXPECT_EQ(a.optimizer->kind, b.optimizer->kind);
    EXPECT_EQ(a.optimizer->step, b.optimizer->step);
    ASSERT_EQ(a.optimizer->f32.size(), b.optimizer->f32.size());
    for (const auto& [name, v] : a.optimizer->f32) {
      ASSERT_EQ(b.optimizer->f32.at(name).size(), v.size());
      EXPECT_EQ(0, std::memcmp(v.data(), b.optimizer->f32.at(name).data(), v.size() * sizeof(float))) << name;
    }
    ASSERT_EQ(a.optimizer->f64.size(), b.optimizer->f64.size());
    for (const auto& [name, v] : a.optimizer->f64) {
      ASSERT_EQ(b.optimizer->f64.at(name).size(), v.size());
      EXPECT_EQ(0, std::memcmp(v.data(), b.optimizer->f64.at(name).data(), v.size() * sizeof(double))) << name;
    }
  }
}

// Expects load_model(path) to throw InputError whose message names the file and contains `what`.
void expect_load_error(const std::string& path, const std::string& what) {
  try {
    gfm::nn::load_model(path);
    ADD_FAILURE() << "expected InputError containing '" << what << "' for " << path;
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find(what), std::string::npos) << "expected '" << what << "' in: " << msg;
  }
}

// --- A model file taken apart and put back together, for damaged files. ---

std::uint64_t fnv1a64(const std::string& s) {
  std::uint64_t h = 14695981039346656037ull;
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

std::uint64_t read_u64(const std::string& b, std::size_t at) {
  std::uint64_t v = 0;
  for (std::size_t i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(static_cast<unsigned char>(b[at + i])) << (8 * i);
  return v;
}

void put_u64(std::string& out, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

struct Parts {
  std::string manifest;  // as text
  std::string payload;
};

Parts split(const std::string& file) {
  const std::uint64_t len = read_u64(file, 12);
  Parts p;
  p.manifest = file.substr(28, len);
  p.payload = file.substr(28 + len);
  return p;
}

// A file with the given manifest text and payload, with valid header and manifest checksum.
std::string assemble(const std::string& manifest, const std::string& payload) {
  std::string out = "GFMMODEL";
  out += std::string("\x01\x00\x00\x00", 4);
  put_u64(out, manifest.size());
  put_u64(out, fnv1a64(manifest));
  return out + manifest + payload;
}

// Rebuilds a file from a manifest object and payload, updating the payload checksum.
std::string assemble(json manifest, const std::string& payload) {
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx", static_cast<unsigned long long>(fnv1a64(payload)));
  manifest["payload"]["fnv1a64"] = hex;
  manifest["payload"]["bytes"] = payload.size();
  return assemble(manifest.dump(), payload);
}

struct ModelFileFixture : ::testing::Test {
  gfm::test::TempDir dir;
  std::string good_path;
  std::string good;  // bytes of a valid checkpoint
  void SetUp() override {
    good_path = dir.file("good.gfm");
    gfm::nn::save_model(good_path, sample_model(true));
    good = gfm::read_file_bytes(good_path);
  }
  std::string write(const std::string& name, const std::string& bytes) { return dir.write(name, bytes); }
};

TEST_F(ModelFileFixture, RoundTripIsBitExact) {
  const ModelFile m = sample_model(true);
  const ModelFile back = gfm::nn::load_model(good_path);
  expect_same(m, back);
  EXPECT_EQ(back.path, good_path);
  // Saving the loaded model again gives the same bytes.
  const std::string again = dir.file("again.gfm");
  gfm::nn::save_model(again, back);
  EXPECT_EQ(gfm::read_file_bytes(again), good);
}

TEST_F(ModelFileFixture, RoundTripWithoutOptimizerOrConstants) {
  ModelFile m = sample_model(false);
  m.constants.clear();
  m.config_json = "";
  const std::string p = dir.file("plain.gfm");
  gfm::nn::save_model(p, m);
  const ModelFile back = gfm::nn::load_model(p);
  EXPECT_FALSE(back.optimizer.has_value());
  EXPECT_TRUE(back.constants.empty());
  EXPECT_EQ(back.config_json, "{}");
  m.config_json = "{}";
  expect_same(m, back);
}

TEST_F(ModelFileFixture, ConfigComesBackAsTheSameJsonValue) {
  ModelFile m = sample_model(false);
  m.config_json = "{ \"b\" : [1, 2.5, \"x\"],\n  \"a\": {\"lr\": 0.001, \"big\": 18446744073709551615} }";
  const std::string p = dir.file("config.gfm");
  gfm::nn::save_model(p, m);
  const ModelFile back = gfm::nn::load_model(p);
  EXPECT_EQ(json::parse(back.config_json), json::parse(m.config_json));
}

TEST_F(ModelFileFixture, LayoutIsAsDocumented) {
  ASSERT_GE(good.size(), 28u);
  EXPECT_EQ(good.substr(0, 8), "GFMMODEL");
  EXPECT_EQ(good.substr(8, 4), std::string("\x01\x00\x00\x00", 4));
  const Parts p = split(good);
  EXPECT_EQ(read_u64(good, 20), fnv1a64(p.manifest));
  const json man = json::parse(p.manifest);
  EXPECT_EQ(man["format"], "gfm-model");
  EXPECT_EQ(man["version"], 1);
  EXPECT_EQ(man["scalar"], "float32");
  EXPECT_EQ(man["config"]["arch"]["radius"], 0.05);
  EXPECT_EQ(man["tensors"].size(), 4u);
  EXPECT_EQ(man["tensors"][1]["name"], "block0/bn/scale");
  EXPECT_EQ(man["tensors"][1]["offset"], 12);
  EXPECT_EQ(man["weights"]["offset"], 0);
  EXPECT_EQ(man["weights"]["bytes"], 4 * small_layout().size());
  EXPECT_EQ(man["payload"]["bytes"], p.payload.size());
  EXPECT_EQ(man["optimizer"]["step"], (std::uint64_t(1) << 40) + 3);
  // The weights are the first payload bytes, little-endian float32.
  const ModelFile m = sample_model(true);
  for (std::size_t i = 0; i < m.weights.size(); ++i) {
    std::uint32_t u = 0;
    for (std::size_t k = 0; k < 4; ++k)
      u |= static_cast<std::uint32_t>(static_cast<unsigned char>(p.payload[4 * i + k])) << (8 * k);
    float f;
    std::memcpy(&f, &u, 4);
    EXPECT_EQ(0, std::memcmp(&f, &m.weights[i], 4)) << i;
  }
  // The kernel points are stored row-major.
  const json& c = man["constants"][0];
  EXPECT_EQ(c["name"], "block0/kernel_points");
  double v01;
  std::memcpy(&v01, p.payload.data() + c["offset"].get<std::size_t>() + 8, 8);
  EXPECT_EQ(v01, m.constants.at("block0/kernel_points")(0, 1));
}

TEST_F(ModelFileFixture, CheckpointContinuesTrainingBitIdentically) {
  const ParamLayout layout = small_layout();
  const std::size_t n = layout.size();
  auto grad = [&](const std::vector<float>& x, std::vector<float>& g) {
    g.resize(n);
    for (std::size_t i = 0; i < n; ++i)
      g[i] = static_cast<float>(std::sin(3.0 * x[i] + static_cast<double>(i)) + 0.1 * x[i]);
  };
  gfm::nn::AdamOptions o;
  o.schedule = gfm::nn::LrSchedule::exponential(1e-2, 1e-3, 30);
  std::vector<float> x0(n);
  std::mt19937_64 rng(3);
  gfm::nn::init_params(layout, x0.data(), rng);

  std::vector<float> xa = x0, g;
  gfm::nn::Adam<float> straight(layout, o);
  for (int it = 0; it < 40; ++it) {
    grad(xa, g);
    straight.step(xa.data(), g.data(), n);
  }

  std::vector<float> xb = x0;
  {
    gfm::nn::Adam<float> first(layout, o);
    for (int it = 0; it < 13; ++it) {
      grad(xb, g);
      first.step(xb.data(), g.data(), n);
    }
    ModelFile ck = gfm::nn::make_model_file(layout, xb.data(), "{}");
    ck.optimizer = first.state();
    gfm::nn::save_model(dir.file("ck.gfm"), ck);
  }
  const ModelFile ck = gfm::nn::load_model(dir.file("ck.gfm"));
  std::vector<float> xc(n);
  gfm::nn::copy_weights(ck, layout, xc.data());
  gfm::nn::Adam<float> second(layout, o);
  ASSERT_TRUE(ck.optimizer.has_value());
  second.restore(*ck.optimizer);
  for (int it = 13; it < 40; ++it) {
    grad(xc, g);
    second.step(xc.data(), g.data(), n);
  }
  EXPECT_EQ(0, std::memcmp(xa.data(), xc.data(), n * sizeof(float)));
}

TEST_F(ModelFileFixture, MissingFileOrFolder) {
  expect_load_error(dir.file("nope.gfm"), "no such file");
  expect_load_error(dir.path.string(), "folder");
}

TEST_F(ModelFileFixture, NotAModelFile) {
  expect_load_error(write("text.gfm", "ply\nformat ascii 1.0\nelement vertex 3\n"), "not a gfm model file");
  expect_load_error(write("short.gfm", "GFX"), "not a gfm model file");
  expect_load_error(write("empty.gfm", ""), "empty file");
  std::string bad = good;
  bad[3] = 'X';
  expect_load_error(write("badmagic.gfm", bad), "not a gfm model file");
}

TEST_F(ModelFileFixture, UnsupportedVersion) {
  std::string bad = good;
  bad[8] = 3;
  expect_load_error(write("v3.gfm", bad), "unsupported model format version 3");
  bad[8] = 0;
  expect_load_error(write("v0.gfm", bad), "unsupported model format version 0");
  // Version 2 is read, but header and manifest must agree on it.
  bad[8] = 2;
  expect_load_error(write("v2.gfm", bad), "version 1 differs from the header's 2");
  bad[8] = 0;
  bad[11] = 1;
  expect_load_error(write("vbig.gfm", bad), "unsupported model format version 16777216");
}

TEST_F(ModelFileFixture, TruncatedAtEverySection) {
  const std::uint64_t L = read_u64(good, 12);
  const json man = json::parse(split(good).manifest);
  const std::size_t payload0 = 28 + L;
  const std::size_t weights_end = payload0 + man["weights"]["bytes"].get<std::size_t>();
  const std::size_t kp_off = payload0 + man["constants"][0]["offset"].get<std::size_t>();
  const std::size_t opt_off = payload0 + man["optimizer"]["arrays"][0]["offset"].get<std::size_t>();
  struct Cut {
    std::size_t at;
    std::string what;
  };
  const std::vector<Cut> cuts = {
      {5, "truncated in the header"},
      {8, "truncated in the header"},
      {27, "truncated in the header"},
      {28, "truncated in the manifest"},
      {28 + L / 2, "truncated in the manifest"},
      {payload0 - 1, "truncated in the manifest"},
      {payload0, "truncated in the weight buffer"},
      {payload0 + 7, "truncated in the weight buffer"},
      {weights_end - 1, "truncated in the weight buffer"},
      {kp_off + 20, "truncated in constant 'block0/kernel_points'"},
      {opt_off + 3, "truncated in optimizer array"},
      {good.size() - 1, "truncated in optimizer array"},
  };
  for (const Cut& c : cuts) {
    SCOPED_TRACE("cut at " + std::to_string(c.at));
    expect_load_error(write("cut" + std::to_string(c.at) + ".gfm", good.substr(0, c.at)), c.what);
  }
}

TEST_F(ModelFileFixture, TrailingBytesAreRejected) {
  expect_load_error(write("long.gfm", good + "x"), "1 unexpected bytes after the payload");
}

TEST_F(ModelFileFixture, CorruptedPayloadOrManifestIsDetected) {
  const std::uint64_t L = read_u64(good, 12);
  for (const std::size_t at : {std::size_t(28 + L), std::size_t(28 + L + 17), good.size() - 1}) {
    std::string bad = good;
    bad[at] = static_cast<char>(bad[at] ^ 0x10);
    expect_load_error(write("flip" + std::to_string(at) + ".gfm", bad), "payload checksum mismatch");
  }
  std::string bad = good;
  const std::size_t at = good.find("block0/bn/scale");
  ASSERT_LT(at, 28 + L);
  bad[at] = 'c';
  expect_load_error(write("flipman.gfm", bad), "manifest checksum mismatch");
}

TEST_F(ModelFileFixture, ManifestNotJson) {
  const Parts p = split(good);
  expect_load_error(write("notjson.gfm", assemble(std::string("{\"format\": \"gfm-model\", "), p.payload)),
                    "manifest is not valid JSON");
  expect_load_error(write("array.gfm", assemble(std::string("[1, 2]"), p.payload)), "manifest: not a JSON object");
}

TEST_F(ModelFileFixture, ManifestMissingOrWrongFields) {
  const Parts p = split(good);
  const json man = json::parse(p.manifest);
  // The rebuild itself gives a loadable file.
  EXPECT_NO_THROW(gfm::nn::load_model(write("rebuilt.gfm", assemble(man, p.payload))));

  struct Edit {
    std::string name;
    std::function<void(json&)> edit;
    std::string what;
  };
  const std::vector<Edit> edits = {
      {"format", [](json& j) { j.erase("format"); }, "missing field 'format'"},
      {"format2", [](json& j) { j["format"] = "other"; }, "format is 'other'"},
      {"version", [](json& j) { j["version"] = 3; }, "version 3 differs"},
      {"scalar", [](json& j) { j["scalar"] = "float16"; }, "unsupported scalar type 'float16'"},
      {"config", [](json& j) { j.erase("config"); }, "missing field 'config'"},
      {"config2", [](json& j) { j["config"] = "text"; }, "'config' is not a JSON object"},
      {"tensors", [](json& j) { j.erase("tensors"); }, "missing field 'tensors'"},
      {"rows", [](json& j) { j["tensors"][2].erase("rows"); }, "missing field 'tensors[2].rows'"},
      {"rows2", [](json& j) { j["tensors"][2]["rows"] = -1; }, "'tensors[2].rows' is not a non-negative integer"},
      {"name", [](json& j) { j["tensors"][0]["name"] = 5; }, "'tensors[0].name' is not a string"},
      {"weights", [](json& j) { j.erase("weights"); }, "missing field 'weights'"},
      {"wbytes", [](json& j) { j["weights"]["bytes"] = 1u << 30; },
       "the weight buffer (bytes 0 to 1073741824) lies outside"},
      {"constdtype", [](json& j) { j["constants"][0]["dtype"] = "int8"; }, "unsupported dtype 'int8'"},
      {"constshape", [](json& j) { j["constants"][0]["rows"] = 14; }, "constant 'block0/kernel_points' is 14 x 3"},
      {"optkind", [](json& j) { j["optimizer"].erase("kind"); }, "missing field 'optimizer.kind'"},
      {"payload", [](json& j) { j.erase("payload"); }, "missing field 'payload'"},
  };
  for (const Edit& e : edits) {
    SCOPED_TRACE(e.name);
    json j = man;
    e.edit(j);
    const std::string file = e.name == "payload" ? assemble(j.dump(), p.payload) : assemble(j, p.payload);
    expect_load_error(write(e.name + ".gfm", file), e.what);
  }
}

TEST_F(ModelFileFixture, TensorsInconsistentWithTheBuffer) {
  const Parts p = split(good);
  const json man = json::parse(p.manifest);
  {
    json j = man;
    j["tensors"][3]["rows"] = 4;  // runs past the weights
    expect_load_error(write("past.gfm", assemble(j, p.payload)), "runs past the end of the weight buffer");
  }
  {
    json j = man;
    j["tensors"][1]["offset"] = 13;
    expect_load_error(write("offset.gfm", assemble(j, p.payload)),
                      "tensor 'block0/bn/scale' starts at offset 13, expected 12");
  }
  {
    json j = man;
    j["tensors"].erase(3);  // the buffer is longer than the tensors
    expect_load_error(write("short.gfm", assemble(j, p.payload)), "inconsistent with the buffer length");
  }
}

TEST_F(ModelFileFixture, NonFiniteWeightsNameTheTensor) {
  const Parts p = split(good);
  const json man = json::parse(p.manifest);
  // Entry 13 of the buffer is block0/bn/scale (offset 12, 1 x 3), col 1.
  std::string payload = p.payload;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(&payload[4 * 13], &nan, 4);
  expect_load_error(write("nan.gfm", assemble(man, payload)),
                    "tensor 'block0/bn/scale' has a non-finite weight (NaN at row 0, col 1)");
  payload = p.payload;
  const float inf = -std::numeric_limits<float>::infinity();
  std::memcpy(&payload[4 * 20], &inf, 4);
  expect_load_error(write("inf.gfm", assemble(man, payload)), "tensor 'head/W' has a non-finite weight (-Inf");
}

TEST_F(ModelFileFixture, CheckLayoutNamesTheFirstMismatchingTensor) {
  const ModelFile m = gfm::nn::load_model(good_path);
  EXPECT_NO_THROW(gfm::nn::check_layout(m, small_layout()));
  auto expect_mismatch = [&](const ParamLayout& l, const std::string& what) {
    try {
      gfm::nn::check_layout(m, l);
      ADD_FAILURE() << "expected a mismatch: " << what;
    } catch (const InputError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(good_path), std::string::npos) << msg;
      EXPECT_NE(msg.find(what), std::string::npos) << "expected '" << what << "' in: " << msg;
    }
  };
  {
    ParamLayout l;
    l.add("block0/W", 4, 3, Init::Zero);
    l.add("block0/bn/scale", 1, 4, Init::One);  // shape differs
    l.add("block0/bn/shift", 1, 4, Init::Zero);
    l.add("head/W", 4, 2, Init::Zero);
    expect_mismatch(l, "tensor 'block0/bn/scale': the network expects 1 x 4, the model has 1 x 3");
  }
  {
    ParamLayout l;
    l.add("block0/W", 4, 3, Init::Zero);
    l.add("block0/bn/gamma", 1, 3, Init::One);  // name differs
    expect_mismatch(
        l, "tensor #1: the network expects 'block0/bn/gamma' (1 x 3), the model has 'block0/bn/scale' (1 x 3)");
  }
  {
    ParamLayout l = small_layout();
    l.add("head/b", 1, 2, Init::Zero);  // the network has more
    expect_mismatch(l, "the network expects tensor 'head/b' (1 x 2) at position 4, the model has only 4 tensors");
  }
  {
    ParamLayout l;
    l.add("block0/W", 4, 3, Init::Zero);  // the model has more
    expect_mismatch(l, "the model has 4 tensors, the network expects 1 (first extra: 'block0/bn/scale', 1 x 3)");
  }
  std::vector<double> values(small_layout().size());
  gfm::nn::copy_weights(m, small_layout(), values.data());
  for (std::size_t i = 0; i < values.size(); ++i) EXPECT_EQ(values[i], static_cast<double>(m.weights[i]));
}

TEST_F(ModelFileFixture, SavingReplacesTheFileAtomically) {
  ModelFile b = sample_model(false);
  b.config_json = R"({"second":true})";
  gfm::nn::save_model(good_path, b);  // over the existing checkpoint
  expect_same(b, gfm::nn::load_model(good_path));
  // No temporary file is left beside it.
  std::size_t files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path)) {
    (void)e;
    ++files;
  }
  EXPECT_EQ(files, 1u);

  // A model that cannot be saved leaves the previous file untouched.
  ModelFile nan = sample_model(false);
  nan.weights[5] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(gfm::nn::save_model(good_path, nan), gfm::InputError);
  expect_same(b, gfm::nn::load_model(good_path));
  files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path)) {
    (void)e;
    ++files;
  }
  EXPECT_EQ(files, 1u);
}

TEST_F(ModelFileFixture, SavingIntoAMissingFolderIsAClearError) {
  const std::string p = dir.file("no/such/folder/model.gfm");
  try {
    gfm::nn::save_model(p, sample_model(false));
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(p), std::string::npos) << msg;
    EXPECT_NE(msg.find("does not exist"), std::string::npos) << msg;
  }
}

TEST_F(ModelFileFixture, SaveRejectsInconsistentModels) {
  const std::string p = dir.file("bad.gfm");
  auto expect_reject = [&](const ModelFile& m, const std::string& what) {
    try {
      gfm::nn::save_model(p, m);
      ADD_FAILURE() << "expected gfm::InputError: " << what;
    } catch (const gfm::InputError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
    EXPECT_FALSE(std::filesystem::exists(p));
  };
  ModelFile m = sample_model(false);
  m.config_json = "{not json";
  expect_reject(m, "config is not valid JSON");
  m.config_json = "[1]";
  expect_reject(m, "config is not a JSON object");
  m = sample_model(false);
  m.weights.pop_back();
  expect_reject(m, "runs past the end of the weight buffer");
  m = sample_model(false);
  m.tensors[1].name = m.tensors[0].name;
  expect_reject(m, "duplicate tensor name 'block0/W'");
  m = sample_model(false);
  m.constants["block0/kernel_points"](2, 1) = std::numeric_limits<double>::infinity();
  expect_reject(m, "constant 'block0/kernel_points' has a non-finite value (+Inf at row 2, col 1)");
  m = sample_model(true);
  m.optimizer->f32["m"][3] = std::numeric_limits<float>::quiet_NaN();
  expect_reject(m, "optimizer array 'm' has a non-finite value at entry 3");
}

}  // namespace
