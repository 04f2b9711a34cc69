// The geodesic oracle's disk cache (private to the library): one folder per mesh,
// cache_dir/geodesic-<geodesic_cache_key>/, holding exact rows (row-<v>.bin) and local
// results (pairs-*.bin, one file per call). A missing or unusable cache only costs time; a
// damaged entry (checksum, length or header mismatch) is ignored with a warning, removed,
// and what it held is recomputed.
#pragma once

#include <cstdint>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

#include "gfm/mesh/mesh.h"

namespace gfm {

class GeodesicCache {
 public:
  // Opens (creating it) the folder of `mesh` under `cache_dir`; stays disabled when
  // cache_dir is empty or the folder cannot be made. Lists the rows on disk and reads every
  // local result into `local` (by pair_key).
  void open(const std::string& cache_dir, const Mesh& mesh, std::unordered_map<std::uint64_t, double>& local);

  // The folder, "" when disabled.
  const std::string& folder() const { return folder_; }

  // Whether a row of v may be on disk (listed at open or written since).
  bool has_row(int v) const { return rows_on_disk_.count(v) > 0; }
  // Reads the row of v; false (and v forgotten) when it is absent or unreadable.
  bool read_row(int v, std::vector<double>& out);
  // Writes the row of v; a failed write is ignored.
  void write_row(int v, const std::vector<double>& r);
  // Writes local results (pair_key, distance) into a new pairs file; a failed write is ignored.
  void write_pairs(const std::vector<std::pair<std::uint64_t, double>>& results);

  // One line per damaged entry met (also printed to stderr).
  const std::vector<std::string>& warnings() const { return warnings_; }

 private:
  // A damaged entry: warns and removes it (what it held is recomputed when asked for).
  void damaged(const std::string& path, const std::string& problem);
  std::string folder_;
  int n_ = 0;
  std::unordered_set<int> rows_on_disk_;
  std::vector<std::string> warnings_;
};

}  // namespace gfm
