// Writes the binary seeds of the fuzz corpora into OUT/mesh/ and OUT/model_file/ (the text
// seeds are committed under tests/fuzz/corpus/): a tetrahedron as binary OFF, binary PLY and
// binary STL, and a small model and a checkpoint written by the toolkit's own save_model,
// each as a whole file and in the assembled form of fuzz_model_file (manifest, NUL,
// payload, the payload checksum replaced by the placeholder). Each seed is run through its
// harness, which must accept it; the program fails otherwise. Usage: fuzz_seeds OUT
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "fuzz/harnesses.h"
#include "gfm/nn/geomfmaps.h"
#include "gfm/nn/model_file.h"
#include "gfm/nn/params.h"

namespace fs = std::filesystem;

namespace {

const float kTetV[4][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
const int kTetF[4][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};

void put_be32(std::string& s, std::uint32_t v) {
  for (int i = 3; i >= 0; --i) s.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
void put_le32(std::string& s, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) s.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
std::uint32_t bits(float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  return u;
}

// Writes a seed after checking that its harness accepts it.
void write(const fs::path& path, const std::string& bytes) {
  const auto* d = reinterpret_cast<const std::uint8_t*>(bytes.data());
  const bool model = path.parent_path().filename() == "model_file";
  const std::string error = model ? gfm_fuzz::run_model_file(d, bytes.size()) : gfm_fuzz::run_mesh(d, bytes.size());
  if (!error.empty()) throw std::runtime_error("seed " + path.string() + " is refused: " + error);
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) throw std::runtime_error("cannot write " + path.string());
}

std::string read(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The mesh harness's first byte: '0' strict OFF, '2' strict PLY, '3' strict STL.
void mesh_seeds(const fs::path& dir) {
  std::string off = "0OFF BINARY\n";
  put_be32(off, 4);
  put_be32(off, 4);
  put_be32(off, 6);
  for (const auto& v : kTetV)
    for (float c : v) put_be32(off, bits(c));
  for (const auto& f : kTetF) {
    put_be32(off, 3);
    for (int c : f) put_be32(off, static_cast<std::uint32_t>(c));
    put_be32(off, 0);
  }
  write(dir / "tet_binary.off", off);

  std::string ply =
      "2ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
      "property float z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n";
  for (const auto& v : kTetV)
    for (float c : v) put_le32(ply, bits(c));
  for (const auto& f : kTetF) {
    ply.push_back(3);
    for (int c : f) put_le32(ply, static_cast<std::uint32_t>(c));
  }
  write(dir / "tet_binary.ply", ply);

  std::string stl = "3" + std::string(80, ' ');
  put_le32(stl, 4);
  for (const auto& f : kTetF) {
    for (int i = 0; i < 3; ++i) put_le32(stl, bits(0.f));  // normal (recomputed by readers)
    for (int c : f)
      for (float x : kTetV[c]) put_le32(stl, bits(x));
    stl.append(2, '\0');  // attribute byte count
  }
  write(dir / "tet_binary.stl", stl);
}

// '0' + the file, and '1' + manifest + NUL + payload with the checksum placeholder.
void model_seeds(const fs::path& dir, const std::string& name, const gfm::nn::ModelFile& m) {
  const fs::path tmp = dir / (name + ".gfm");
  gfm::nn::save_model(tmp.string(), m);  // the toolkit's writer
  const std::string file = read(tmp);
  fs::remove(tmp);
  write(dir / (name + "_file"), "0" + file);
  std::uint64_t len = 0;
  for (int i = 0; i < 8; ++i) len |= static_cast<std::uint64_t>(static_cast<unsigned char>(file[12 + i])) << (8 * i);
  std::string manifest = file.substr(28, len);
  const std::string payload = file.substr(28 + len);
  const std::string key = "\"fnv1a64\": \"";
  const size_t at = manifest.rfind(key);
  if (at == std::string::npos) throw std::runtime_error("no payload checksum in the manifest");
  manifest.replace(at + key.size(), 16, std::string(16, '@'));
  write(dir / (name + "_assembled"), "1" + manifest + std::string(1, '\0') + payload);
}

void write_seeds(const fs::path& out) {
  fs::create_directories(out / "mesh");
  fs::create_directories(out / "model_file");
  mesh_seeds(out / "mesh");

  // A two-level network of the smallest widths, 3 kernel points, 4 features.
  gfm::nn::GeomFmapsConfig config;
  config.network.widths = {8, 16};
  config.network.kernel_size = 3;
  config.network.out_features = 4;
  config.k = 4;
  config.orient = 1;
  config.orient_features = 2;
  config.limits.conv = {20, 30};
  config.limits.pool = {25};
  gfm::nn::GeomFmaps<float> model(config);
  std::vector<float> params(model.num_params());
  std::mt19937_64 rng(1);
  gfm::nn::init_params(model.layout(), params.data(), rng);
  gfm::nn::ModelFile m = model.to_model_file(params.data());
  model_seeds(out / "model_file", "model", m);

  gfm::nn::OptimizerState state;
  state.kind = "adam";
  state.step = 3;
  state.f32["m"] = std::vector<float>(params.size(), 0.25f);
  state.f64["v"] = std::vector<double>(4, 0.5);
  m.optimizer = state;
  model_seeds(out / "model_file", "checkpoint", m);
  std::cout << "seeds written to " << out.string() << " (" << params.size() << " weights in the model)\n";
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: fuzz_seeds OUT\n";
    return 2;
  }
  try {
    write_seeds(argv[1]);
  } catch (const std::exception& e) {
    std::cerr << "fuzz_seeds: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
