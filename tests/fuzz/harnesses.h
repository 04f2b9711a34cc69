// The fuzz harnesses' bodies, shared by the libFuzzer entry points (fuzz_*.cpp) and by the
// regression tests (test_fuzz_regressions.cpp), which run every kept finding through the
// same code. Each function runs one input as a user's file would go through the toolkit and
// returns the gfm::InputError's message, or "" when the input was accepted. Anything else
// that comes out (another exception, a sanitizer report, a crash) is a finding.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "fuzz/fuzz_util.h"
#include "gfm/data/correspondence.h"
#include "gfm/mesh/mesh.h"
#include "gfm/mesh/orientation.h"
#include "gfm/nn/geomfmaps.h"
#include "gfm/nn/model_file.h"
#include "gfm/train/trainer.h"
#include "gfm/util/error.h"

namespace gfm_fuzz {

// read_mesh, all four formats. The first byte chooses the format (bits 0-1: OFF, OBJ, PLY,
// STL; the printable '0'-'3') and the check policy (bit 2, '4'-'7': every check allowed, so
// that validation runs to its end on meshes the default policy refuses); the rest is the
// file. A mesh the default policy accepts then goes through orient_faces, which the
// orientation term runs on every input.
inline std::string run_mesh(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return "";
  static const char* const names[] = {"input.off", "input.obj", "input.ply", "input.stl"};
  const std::string path = temp_folder().write(names[data[0] & 3], data + 1, size - 1);
  gfm::MeshCheckPolicy policy;
  const bool lenient = (data[0] & 4) != 0;
  if (lenient)
    policy.allow_degenerate = policy.allow_unreferenced = policy.allow_non_manifold = policy.allow_components = true;
  try {
    gfm::MeshReport report;
    const gfm::Mesh mesh = gfm::read_mesh(path, policy, &report);
    if (!lenient) gfm::orient_faces(mesh, path);
  } catch (const gfm::InputError& e) {
    return e.what();
  }
  return "";
}

// The correspondence readers. The first byte chooses the reader (value % 3: read_vts,
// read_map, read_matrix; '0', '1', '2') and, for the index files, whether the range is
// checked (value / 3 odd, '3' and '4': a mesh of 100 vertices, and for read_map 10 lines);
// the rest is the file.
inline std::string run_correspondence(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return "";
  const int reader = data[0] % 3;
  const bool ranged = (data[0] / 3) % 2 == 1;
  static const char* const names[] = {"input.vts", "input.map", "input.txt"};
  const std::string path = temp_folder().write(names[reader], data + 1, size - 1);
  try {
    if (reader == 0) gfm::read_vts(path, ranged ? 100 : 0);
    if (reader == 1) gfm::read_map(path, ranged ? 10 : 0, ranged ? 100 : 0);
    if (reader == 2) gfm::read_matrix(path);
  } catch (const gfm::InputError& e) {
    return e.what();
  }
  return "";
}

namespace detail {

inline std::uint64_t fnv1a64(const std::string& s) {
  std::uint64_t h = 14695981039346656037ull;
  for (const char c : s) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ull;
  }
  return h;
}

inline void put_le(std::string& out, std::uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

// manifest NUL payload -> a model file with a valid header, and the payload's checksum in
// place of every "@@@@@@@@@@@@@@@@" of the manifest.
inline std::string assemble_model_file(const std::string& body) {
  const std::size_t nul = body.find('\0');
  std::string manifest = body.substr(0, nul);
  const std::string payload = nul == std::string::npos ? std::string() : body.substr(nul + 1);
  static const char* digits = "0123456789abcdef";
  std::string hex(16, '0');
  std::uint64_t h = fnv1a64(payload);
  for (int i = 15; i >= 0; --i, h >>= 4) hex[static_cast<std::size_t>(i)] = digits[h & 15];
  const std::string placeholder(16, '@');
  for (std::size_t at = manifest.find(placeholder); at != std::string::npos; at = manifest.find(placeholder, at + 16))
    manifest.replace(at, 16, hex);
  std::string file = "GFMMODEL";
  put_le(file, 1, 4);
  put_le(file, manifest.size(), 8);
  put_le(file, fnv1a64(manifest), 8);
  return file + manifest + payload;
}

}  // namespace detail

// The model-file loader as gfm-match --model runs it: load_model, config_from_json on the
// file's configuration, the network it describes, and load_model_file (weights against the
// network's layout, kernel points). The first byte chooses the mode. Even ('0'): the rest is
// the whole file. Odd ('1'): the rest is a manifest, a NUL byte and a payload, and the
// harness writes the header and the checksums (assemble_model_file), so that mutations reach
// the reader beyond its two checksums.
inline std::string run_model_file(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return "";
  std::string bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  if (data[0] % 2 == 1) bytes = detail::assemble_model_file(bytes);
  const std::string path =
      temp_folder().write("input.gfm", reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
  try {
    const gfm::nn::ModelFile file = gfm::nn::load_model(path);
    const gfm::nn::GeomFmapsConfig config = gfm::nn::config_from_json(file.config_json, path);
    gfm::nn::GeomFmaps<float> model(config);
    std::vector<float> params;
    model.load_model_file(file, params);
  } catch (const gfm::InputError& e) {
    return e.what();
  }
  return "";
}

// The JSON configuration parsers. The first byte chooses the parser. Even ('0'): gfm-train's
// training configuration, train_config_from_json then validate_train_config, as gfm-train
// runs them. Odd ('1'): a model's configuration, config_from_json, then the network it
// describes is declared, as gfm-match --model does. The rest is the JSON text.
inline std::string run_config(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return "";
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  try {
    if (data[0] % 2 == 0) {
      const gfm::TrainConfig c = gfm::train_config_from_json(text, "train.json");
      gfm::validate_train_config(c, "train.json");
    } else {
      const gfm::nn::GeomFmapsConfig c = gfm::nn::config_from_json(text, "model config");
      gfm::nn::GeomFmaps<float> model(c);
    }
  } catch (const gfm::InputError& e) {
    return e.what();
  }
  return "";
}

}  // namespace gfm_fuzz
