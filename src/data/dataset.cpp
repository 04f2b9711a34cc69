#include "gfm/data/dataset.h"

#include <algorithm>
#include <filesystem>
#include <sstream>

#include "gfm/util/error.h"
#include "gfm/util/fileio.h"

namespace gfm {

namespace fs = std::filesystem;

namespace {

// A shape name is a file name in off/ without its extension: no folders, nothing hidden,
// so that neither a mesh read nor a map written (SOURCE_TARGET.map) can leave its folder.
void check_shape_name(const std::string& name, const std::string& where) {
  if (name.empty() || name[0] == '.' || name.find_first_of("/\\") != std::string::npos)
    throw InputError(where + ": '" + name +
                     "' is not a shape name (a mesh's file name in off/ without its extension; no folders)");
}

std::vector<std::string> read_names(const std::string& path) {
  std::istringstream in(read_file_bytes(path));
  std::vector<std::string> names;
  std::string tok;
  while (in >> tok) names.push_back(tok);
  return names;
}

}  // namespace

std::string Dataset::mesh_path(const std::string& name) const {
  check_shape_name(name, root);
  for (const char* ext : {".off", ".obj", ".ply", ".stl"}) {
    const fs::path p = fs::path(root) / "off" / (name + ext);
    if (fs::exists(p)) return p.string();
  }
  throw InputError(root + ": no mesh named '" + name + "' in " + (fs::path(root) / "off").string());
}

std::string Dataset::vts_path(const std::string& name, bool symmetric) const {
  const fs::path p = fs::path(root) / "corres" / (name + (symmetric ? ".sym.vts" : ".vts"));
  return fs::exists(p) ? p.string() : std::string();
}

const std::vector<std::string>& Dataset::split(const std::string& which) const {
  if (which == "all") return shapes;
  const auto& s = which == "train" ? train : which == "test" ? test : shapes;
  if (which != "train" && which != "test")
    throw InputError("unknown split '" + which + "' (expected train, test or all)");
  if (s.empty()) throw InputError(root + ": no split '" + which + "' (expected " + root + "/splits/" + which + ".txt)");
  return s;
}

Dataset open_dataset(const std::string& root) {
  Dataset d;
  d.root = root;
  const fs::path off = fs::path(root) / "off";
  if (!fs::is_directory(off)) throw InputError(root + ": not a dataset folder (no off/ subfolder)");
  for (const auto& e : fs::directory_iterator(off)) {
    const std::string ext = file_extension(e.path().string());
    if (e.is_regular_file() && (ext == ".off" || ext == ".obj" || ext == ".ply" || ext == ".stl"))
      d.shapes.push_back(e.path().stem().string());
  }
  std::sort(d.shapes.begin(), d.shapes.end());
  if (d.shapes.empty()) throw InputError(off.string() + ": no meshes");
  for (auto [file, list] : {std::pair{"train.txt", &d.train}, std::pair{"test.txt", &d.test}}) {
    const fs::path p = fs::path(root) / "splits" / file;
    if (!fs::exists(p)) continue;
    *list = read_names(p.string());
    for (const auto& n : *list)
      if (!std::binary_search(d.shapes.begin(), d.shapes.end(), n))
        throw InputError(p.string() + ": names shape '" + n + "', which is not in " + off.string());
  }
  return d;
}

std::vector<std::pair<std::string, std::string>> unordered_pairs(const std::vector<std::string>& names) {
  std::vector<std::pair<std::string, std::string>> pairs;
  for (size_t i = 0; i < names.size(); ++i)
    for (size_t j = i + 1; j < names.size(); ++j) pairs.emplace_back(names[i], names[j]);
  return pairs;
}

std::vector<std::pair<std::string, std::string>> read_pair_list(const std::string& path) {
  std::istringstream in(read_file_bytes(path));
  std::vector<std::pair<std::string, std::string>> pairs;
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    std::istringstream ls(line);
    std::string a, b, extra;
    if (!(ls >> a)) continue;
    if (!(ls >> b) || (ls >> extra))
      throw InputError(path + ":" + std::to_string(lineno) + ": expected two shape names 'SOURCE TARGET'");
    check_shape_name(a, path + ":" + std::to_string(lineno));
    check_shape_name(b, path + ":" + std::to_string(lineno));
    pairs.emplace_back(a, b);
  }
  if (pairs.empty()) throw InputError(path + ": no pairs");
  return pairs;
}

}  // namespace gfm
