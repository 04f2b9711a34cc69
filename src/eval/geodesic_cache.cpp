#include "eval/geodesic_cache.h"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <exception>
#include <filesystem>

#include "eval/geodesic_local.h"
#include "gfm/eval/geodesic.h"
#include "gfm/spectral/shape.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"

namespace gfm {
namespace {

namespace fs = std::filesystem;

// Cache file formats (little-endian host layout):
//   row-<v>.bin:   magic "GFMGROW1", int64 #V, int64 source, #V doubles
//   pairs-*.bin:   magic "GFMGPRS1", int64 #V, int64 count, count x (int32 a, int32 b, double d)
constexpr char kRowMagic[8] = {'G', 'F', 'M', 'G', 'R', 'O', 'W', '1'};
constexpr char kPairsMagic[8] = {'G', 'F', 'M', 'G', 'P', 'R', 'S', '1'};

template <typename T>
void put(std::string& s, const T& x) {
  s.append(reinterpret_cast<const char*>(&x), sizeof(T));
}
template <typename T>
bool get(const std::string& s, std::size_t& pos, T& x) {
  if (pos + sizeof(T) > s.size()) return false;
  std::memcpy(&x, s.data() + pos, sizeof(T));
  pos += sizeof(T);
  return true;
}

// A cache file's bytes; false when it cannot be read (a missing entry is not an error).
bool read_bytes(const fs::path& p, std::string& out) {
  try {
    out = read_file_bytes(p.string());
    return true;
  } catch (const InputError&) {
    return false;
  }
}

}  // namespace

std::string geodesic_cache_key(const Mesh& mesh) {
  std::uint64_t h = hash_bytes("gfm-geodesic-v1", 15);
  const std::int64_t nv = mesh.V.rows(), nf = mesh.F.rows();
  h = hash_bytes(&nv, sizeof nv, h);
  h = hash_bytes(&nf, sizeof nf, h);
  h = hash_bytes(mesh.V.data(), sizeof(double) * static_cast<std::size_t>(mesh.V.size()), h);
  h = hash_bytes(mesh.F.data(), sizeof(int) * static_cast<std::size_t>(mesh.F.size()), h);
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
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
  for (const auto& e : fs::directory_iterator(folder_, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("row-", 0) == 0 && e.path().extension() == ".bin") {
      try {
        const int v = std::stoi(name.substr(4));
        if (v >= 0 && v < n) rows_on_disk_.insert(v);
      } catch (...) {
      }
    } else if (name.rfind("pairs-", 0) == 0 && e.path().extension() == ".bin") {
      std::string s;
      if (!read_bytes(e.path(), s) || s.size() < 24 || std::memcmp(s.data(), kPairsMagic, 8) != 0) continue;
      std::size_t pos = 8;
      std::int64_t nv = 0, count = 0;
      get(s, pos, nv);
      get(s, pos, count);
      if (nv != n || count < 0 || s.size() != 24 + static_cast<std::size_t>(count) * 16) continue;
      for (std::int64_t i = 0; i < count; ++i) {
        std::int32_t a = 0, b = 0;
        double d = 0;
        get(s, pos, a);
        get(s, pos, b);
        get(s, pos, d);
        if (a >= 0 && a < n && b >= 0 && b < n) local[pair_key(a, b)] = d;
      }
    }
  }
}

bool GeodesicCache::read_row(int v, std::vector<double>& out) {
  if (!has_row(v)) return false;
  const int n = n_;
  std::string s;
  const fs::path p = fs::path(folder_) / ("row-" + std::to_string(v) + ".bin");
  std::int64_t nv = 0, src = 0;
  std::size_t pos = 8;
  if (!read_bytes(p, s) || s.size() != 24 + 8 * static_cast<std::size_t>(n) || std::memcmp(s.data(), kRowMagic, 8) != 0 ||
      !get(s, pos, nv) || !get(s, pos, src) || nv != n || src != v) {
    rows_on_disk_.erase(v);
    return false;
  }
  out.resize(static_cast<std::size_t>(n));
  std::memcpy(out.data(), s.data() + 24, 8 * static_cast<std::size_t>(n));
  return true;
}

void GeodesicCache::write_row(int v, const std::vector<double>& r) {
  if (folder_.empty()) return;
  std::string s;
  s.reserve(24 + 8 * r.size());
  s.append(kRowMagic, 8);
  put(s, static_cast<std::int64_t>(n_));
  put(s, static_cast<std::int64_t>(v));
  s.append(reinterpret_cast<const char*>(r.data()), 8 * r.size());
  try {
    atomic_write_string((fs::path(folder_) / ("row-" + std::to_string(v) + ".bin")).string(), s, Durability::cache);
    rows_on_disk_.insert(v);
  } catch (const std::exception&) {
  }
}

void GeodesicCache::write_pairs(const std::vector<std::pair<std::uint64_t, double>>& results) {
  if (folder_.empty() || results.empty()) return;
  std::string s;
  s.append(kPairsMagic, 8);
  put(s, static_cast<std::int64_t>(n_));
  put(s, static_cast<std::int64_t>(results.size()));
  for (auto& [k, d] : results) {
    put(s, static_cast<std::int32_t>(k >> 32));
    put(s, static_cast<std::int32_t>(k & 0xffffffffu));
    put(s, d);
  }
  // A unique name per write: concurrent runs never overwrite each other's results.
  static std::atomic<unsigned> counter{0};
  const auto now = std::chrono::system_clock::now().time_since_epoch().count();
  char name[96];
  std::snprintf(name, sizeof name, "pairs-%lld-%d-%u.bin", static_cast<long long>(now), static_cast<int>(::getpid()),
                counter++);
  try {
    atomic_write_string((fs::path(folder_) / name).string(), s, Durability::cache);
  } catch (const std::exception&) {
  }
}

}  // namespace gfm
