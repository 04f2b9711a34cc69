#include "eval/geodesic_cache.h"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <exception>
#include <filesystem>
#include <iostream>

#include "eval/geodesic_local.h"
#include "gfm/eval/geodesic.h"
#include "gfm/util/binary.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"

namespace gfm {
namespace {

namespace fs = std::filesystem;

// Cache entries, sealed (util/binary.h: little-endian, checksums of header and payload):
//   row-<v>.bin:   magic "GFMGROW2", i64 #V, i64 source, checksums; payload: #V doubles
//   pairs-*.bin:   magic "GFMGPRS2", i64 #V, i64 count, checksums;
//                  payload: count x (i32 a, i32 b, double d)
// Version 1 (magic ...1, host byte order, no checksums) lived in folders of another key, so
// its entries are not read and their distances are recomputed.
constexpr char kRowMagic[8] = {'G', 'F', 'M', 'G', 'R', 'O', 'W', '2'};
constexpr char kPairsMagic[8] = {'G', 'F', 'M', 'G', 'P', 'R', 'S', '2'};
constexpr const char* kKeyTag = "gfm-geodesic-v2";

// Reads the header of an entry with the given magic, then its checksums; returns the two
// int64 fields. Throws InputError naming the file.
std::pair<std::int64_t, std::int64_t> read_header(BinaryReader& in, const char* magic) {
  if (std::memcmp(in.bytes(8, "the magic number"), magic, 8) != 0) in.fail("not a geodesic cache entry (bad magic)");
  const std::int64_t nv = in.i64("the header"), x = in.i64("the header");
  check_sealed_entry(in);
  return {nv, x};
}

}  // namespace

std::string geodesic_cache_key(const Mesh& mesh) {
  BinaryWriter w;
  w.bytes(kKeyTag, std::strlen(kKeyTag));
  w.i64(mesh.V.rows());
  w.i64(mesh.F.rows());
  w.f64s(mesh.V.data(), static_cast<std::size_t>(mesh.V.size()));
  w.i32s(mesh.F.data(), static_cast<std::size_t>(mesh.F.size()));
  return hex64(fnv1a64(w.str()));
}

void GeodesicCache::damaged(const std::string& path, const std::string& problem) {
  warnings_.push_back(problem + "; the cached distances are ignored and recomputed");
  std::cerr << "warning: " << warnings_.back() << "\n";
  std::error_code ec;
  fs::remove(path, ec);  // recomputed results go to a new entry
}

void GeodesicCache::open(const std::string& cache_dir, const Mesh& mesh,
                         std::unordered_map<std::uint64_t, double>& local) {
  if (cache_dir.empty()) return;
  n_ = mesh.num_vertices();
  const int n = n_;
  folder_ = (fs::path(cache_dir) / ("geodesic-" + geodesic_cache_key(mesh))).string();
  std::error_code ec;
  fs::create_directories(folder_, ec);
  if (!fs::is_directory(folder_, ec)) {
    folder_.clear();  // an unusable cache only costs time
    return;
  }
  remove_orphan_temporaries(folder_);  // rows a killed run was writing

  std::vector<fs::path> pairs_files;
  for (const auto& e : fs::directory_iterator(folder_, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("row-", 0) == 0 && e.path().extension() == ".bin") {
      try {
        const int v = std::stoi(name.substr(4));
        if (v >= 0 && v < n) rows_on_disk_.insert(v);
      } catch (...) {
      }
    } else if (name.rfind("pairs-", 0) == 0 && e.path().extension() == ".bin") {
      pairs_files.push_back(e.path());
    }
  }
  for (const fs::path& p : pairs_files) {
    std::string s;
    try {
      s = read_file_bytes(p.string());
    } catch (const InputError&) {
      continue;  // gone meanwhile (a missing entry is not an error)
    }
    try {
      BinaryReader in(s, p.string());
      const auto [nv, count] = read_header(in, kPairsMagic);
      if (nv != n) in.fail("made for " + std::to_string(nv) + " vertices, the mesh has " + std::to_string(n));
      if (count < 0 || static_cast<std::uint64_t>(count) != in.remaining() / 16 || in.remaining() % 16 != 0)
        in.fail(std::to_string(count) + " pairs announced, the payload holds " + std::to_string(in.remaining()) +
                " bytes");
      std::vector<std::pair<std::uint64_t, double>> entries;
      entries.reserve(static_cast<std::size_t>(count));
      for (std::int64_t i = 0; i < count; ++i) {
        const std::int32_t a = in.i32("a pair"), b = in.i32("a pair");
        const double d = in.f64("a pair");
        if (a < 0 || a >= n || b < 0 || b >= n)
          in.fail("pair (" + std::to_string(a) + ", " + std::to_string(b) + ") out of range");
        entries.push_back({pair_key(a, b), d});
      }
      for (const auto& [k, d] : entries) local[k] = d;
    } catch (const InputError& e) {
      damaged(p.string(), e.what());
    }
  }
}

bool GeodesicCache::read_row(int v, std::vector<double>& out) {
  if (!has_row(v)) return false;
  const std::string p = (fs::path(folder_) / ("row-" + std::to_string(v) + ".bin")).string();
  std::string s;
  try {
    s = read_file_bytes(p);
  } catch (const InputError&) {
    rows_on_disk_.erase(v);
    return false;
  }
  try {
    BinaryReader in(s, p);
    const auto [nv, src] = read_header(in, kRowMagic);
    if (nv != n_ || src != v)
      in.fail("holds the row of vertex " + std::to_string(src) + " of " + std::to_string(nv) + ", expected vertex " +
              std::to_string(v) + " of " + std::to_string(n_));
    if (in.remaining() != 8 * static_cast<std::size_t>(n_))
      in.fail("payload of " + std::to_string(in.remaining()) + " bytes, expected " + std::to_string(8 * n_));
    std::vector<double> r(static_cast<std::size_t>(n_));
    in.f64s(r.data(), r.size(), "the row");
    out = std::move(r);
    return true;
  } catch (const InputError& e) {
    rows_on_disk_.erase(v);
    damaged(p, e.what());
    return false;
  }
}

void GeodesicCache::write_row(int v, const std::vector<double>& r) {
  if (folder_.empty()) return;
  BinaryWriter header, payload;
  header.bytes(kRowMagic, 8);
  header.i64(n_);
  header.i64(v);
  payload.f64s(r.data(), r.size());
  try {
    atomic_write_string((fs::path(folder_) / ("row-" + std::to_string(v) + ".bin")).string(),
                        sealed_entry(header, payload), Durability::cache);
    rows_on_disk_.insert(v);
  } catch (const std::exception& e) {
    warn_cache_write_failure(e);
  }
}

void GeodesicCache::write_pairs(const std::vector<std::pair<std::uint64_t, double>>& results) {
  if (folder_.empty() || results.empty()) return;
  BinaryWriter header, payload;
  header.bytes(kPairsMagic, 8);
  header.i64(n_);
  header.i64(static_cast<std::int64_t>(results.size()));
  for (auto& [k, d] : results) {
    payload.i32(static_cast<std::int32_t>(k >> 32));
    payload.i32(static_cast<std::int32_t>(k & 0xffffffffu));
    payload.f64(d);
  }
  // A unique name per write: concurrent runs never overwrite each other's results.
  static std::atomic<unsigned> counter{0};
  const auto now = std::chrono::system_clock::now().time_since_epoch().count();
  char name[96];
  std::snprintf(name, sizeof name, "pairs-%lld-%d-%u.bin", static_cast<long long>(now), static_cast<int>(::getpid()),
                counter++);
  try {
    atomic_write_string((fs::path(folder_) / name).string(), sealed_entry(header, payload), Durability::cache);
  } catch (const std::exception& e) {
    warn_cache_write_failure(e);
  }
}

}  // namespace gfm
