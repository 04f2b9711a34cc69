// A dataset folder in the FAUST_r layout:
//   ROOT/off/NAME.off (or .obj/.ply), ROOT/corres/NAME.vts and NAME.sym.vts (optional),
//   ROOT/splits/train.txt and test.txt (optional; one shape name per line).
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace gfm {

struct Dataset {
  std::string root;
  std::vector<std::string> shapes;  // every mesh in ROOT/off, sorted by name
  std::vector<std::string> train;   // from splits/train.txt (empty if absent)
  std::vector<std::string> test;    // from splits/test.txt (empty if absent)

  std::string mesh_path(const std::string& name) const;
  // Ground truth of a shape; "" when the file does not exist.
  std::string vts_path(const std::string& name, bool symmetric = false) const;
  // The names of a split: "train", "test" or "all".
  const std::vector<std::string>& split(const std::string& which) const;
};

// Opens ROOT; throws InputError if ROOT/off is missing or holds no mesh, or a split names
// a shape that is not there.
Dataset open_dataset(const std::string& root);

// All unordered pairs (i < j) of the names, in order: the paper's test pairs
// (190 for the 20 FAUST_r test shapes).
std::vector<std::pair<std::string, std::string>> unordered_pairs(const std::vector<std::string>& names);

// Reads a list of pairs, one "SOURCE TARGET" per line; a name with a folder in it (or a
// leading dot) is refused, so that the maps written for the pairs stay in their folder.
std::vector<std::pair<std::string, std::string>> read_pair_list(const std::string& path);

}  // namespace gfm
