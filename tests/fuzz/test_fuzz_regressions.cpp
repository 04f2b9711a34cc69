// The fuzz harnesses' code in the default suite. Every seed of the corpora runs through its
// harness (harnesses.h), and every input a harness once failed on (tests/fuzz/regressions/
// HARNESS/NAME) must now end in the InputError listed below for it. Under the sanitizers
// (scripts/sanitize.sh, a CI step) these are also checked for memory errors and undefined behaviour.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>

#include "fuzz/harnesses.h"

namespace fs = std::filesystem;

namespace {

const fs::path kFuzzDir = fs::path(__FILE__).parent_path();

std::string read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Runs the named harness on the bytes; returns "" (accepted) or the InputError's message.
std::string run(const std::string& harness, const std::string& bytes) {
  const auto* d = reinterpret_cast<const std::uint8_t*>(bytes.data());
  if (harness == "mesh") return gfm_fuzz::run_mesh(d, bytes.size());
  if (harness == "correspondence") return gfm_fuzz::run_correspondence(d, bytes.size());
  if (harness == "model_file") return gfm_fuzz::run_model_file(d, bytes.size());
  if (harness == "config") return gfm_fuzz::run_config(d, bytes.size());
  ADD_FAILURE() << "no harness " << harness;
  return "";
}

// The kept findings: harness/file -> a fragment of the error it must now end in.
// Each input now stops at the first check it fails, which may come before the check written
// for it (a control byte, say, before the unknown format); those checks have targeted cases
// of their own in tests/mesh/test_formats.cpp (MeshFormats.PlyHeadersAreCheckedLineByLine,
// MeshFormats.ObjCornersAndErrors).
const std::map<std::string, std::string> kFindings = {
    // OpenMesh's PLY header parser wrote through a missing element (SEGV).
    {"mesh/ply_property_before_element", "PLY header: unknown keyword"},
    // OpenMesh's PLY header parser looped without end on an unknown format.
    {"mesh/ply_unknown_format_hangs", "input.ply:2: PLY header: control character 30"},
    // ... and on a header line that a form feed splits otherwise than OpenMesh does.
    {"mesh/ply_form_feed_in_header_hangs", "input.ply:3: PLY header: control character 12"},
    // ... and through a missing element behind an upper-case magic word, which OpenMesh takes.
    {"mesh/ply_upper_case_magic", "not a PLY file (first word is 'PLY', expected ply)"},
    // OpenMesh grew a list to its declared count (2 GB) whatever the line held.
    {"mesh/ply_list_count_beyond_line", "its line does not hold"},
    // OpenMesh's OBJ reader aborted (assertion) on a face without a readable corner.
    {"mesh/obj_face_without_vertex", "input.obj:2: vertex 0: '0BBBBBBB' is not a number"},
    // nlohmann's out_of_range (a number beyond double) escaped load_model.
    {"model_file/manifest_number_overflow", "manifest is not valid JSON"},
};

// The seeds that are valid files (the others are near-valid: they must be refused).
const std::set<std::string> kValidSeeds = {
    "mesh/tet.off",
    "mesh/tet_coff.off",
    "mesh/tet_4noff.off",
    "mesh/quad_lenient.off",
    "mesh/tet.obj",
    "mesh/quad_lenient.obj",
    "mesh/tet_ascii.ply",
    "mesh/tet_colour.ply",
    "mesh/tet_ascii.stl",
    "correspondence/tet.vts",
    "correspondence/ranged.vts",
    "correspondence/tet.map",
    "correspondence/ranged.map",
    "correspondence/identity.txt",
    "correspondence/column.txt",
    "config/train.json",
    "config/train_all_fields.json",
    "config/model.json",
    "config/model_default.json",
};

}  // namespace

TEST(FuzzSeeds, ValidSeedsAreAcceptedAndTheOthersRefused) {
  int n = 0;
  for (const char* harness : {"mesh", "correspondence", "config"}) {
    for (const auto& e : fs::directory_iterator(kFuzzDir / "corpus" / harness)) {
      const std::string key = std::string(harness) + "/" + e.path().filename().string();
      const std::string error = run(harness, read_bytes(e.path()));
      if (kValidSeeds.count(key)) {
        EXPECT_EQ(error, "") << key;
      } else {
        EXPECT_NE(error, "") << key << " was accepted";
      }
      ++n;
    }
  }
  EXPECT_GE(n, static_cast<int>(kValidSeeds.size()) + 5);
}

TEST(FuzzRegressions, EveryKeptInputEndsInItsError) {
  std::set<std::string> seen;
  for (const char* harness : {"mesh", "correspondence", "model_file", "config"}) {
    const fs::path dir = kFuzzDir / "regressions" / harness;
    if (!fs::is_directory(dir)) continue;
    for (const auto& e : fs::directory_iterator(dir)) {
      const std::string key = std::string(harness) + "/" + e.path().filename().string();
      seen.insert(key);
      const auto it = kFindings.find(key);
      if (it == kFindings.end()) {
        ADD_FAILURE() << key << " has no entry in kFindings";
        continue;
      }
      const std::string error = run(harness, read_bytes(e.path()));
      EXPECT_NE(error.find(it->second), std::string::npos)
          << key << ": got '" << error << "', expected '" << it->second << "'";
    }
  }
  for (const auto& [key, fragment] : kFindings) EXPECT_TRUE(seen.count(key)) << key << " is listed but missing";
}
