#include "gfm/spectral/shape.h"

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "gfm/util/error.h"
#include "gfm/util/fileio.h"

namespace gfm {

namespace fs = std::filesystem;

std::uint64_t hash_bytes(const void* data, std::size_t size, std::uint64_t seed) {
  // FNV-1a over 8-byte words, with a final avalanche (splitmix64).
  const unsigned char* p = static_cast<const unsigned char*>(data);
  std::uint64_t h = seed ^ (size * 0x100000001b3ull);
  std::size_t i = 0;
  for (; i + 8 <= size; i += 8) {
    std::uint64_t w;
    std::memcpy(&w, p + i, 8);
    h = (h ^ w) * 0x100000001b3ull;
    h ^= h >> 29;
  }
  for (; i < size; ++i) h = (h ^ p[i]) * 0x100000001b3ull;
  h ^= h >> 30;
  h *= 0xbf58476d1ce4e5b9ull;
  h ^= h >> 27;
  h *= 0x94d049bb133111ebull;
  h ^= h >> 31;
  return h;
}

namespace {

constexpr char kBasisMagic[8] = {'G', 'F', 'M', 'B', 'A', 'S', 'I', 'S'};
// 2: the one-piece eigen-solve checks its count against the inertia; a basis of a symmetric
// mesh cached by version 1 can lack a copy of a repeated eigenvalue, so it is recomputed.
constexpr std::uint32_t kBasisVersion = 2;

std::string hex(std::uint64_t x) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(x));
  return buf;
}

bool read_cached_basis(const std::string& file, const std::string& key, int nv, int k, Basis& out) {
  std::ifstream in(file, std::ios::binary);
  if (!in) return false;
  char magic[8];
  std::uint32_t version = 0, keylen = 0;
  std::int64_t n = 0, kk = 0;
  in.read(magic, 8);
  in.read(reinterpret_cast<char*>(&version), 4);
  in.read(reinterpret_cast<char*>(&keylen), 4);
  if (!in || std::memcmp(magic, kBasisMagic, 8) != 0 || version != kBasisVersion || keylen > 4096) return false;
  std::string stored(keylen, '\0');
  in.read(stored.data(), keylen);
  in.read(reinterpret_cast<char*>(&n), 8);
  in.read(reinterpret_cast<char*>(&kk), 8);
  if (!in || stored != key || n != nv || kk != k) return false;
  out.evals.resize(k);
  out.evecs.resize(nv, k);
  in.read(reinterpret_cast<char*>(out.evals.data()), sizeof(double) * k);
  in.read(reinterpret_cast<char*>(out.evecs.data()), sizeof(double) * static_cast<std::size_t>(nv) * k);
  return static_cast<bool>(in) && out.evals.allFinite() && out.evecs.allFinite();
}

void write_cached_basis(const std::string& file, const std::string& key, const Basis& b) {
  std::ostringstream out(std::ios::binary);
  const std::uint32_t keylen = static_cast<std::uint32_t>(key.size());
  const std::int64_t n = b.evecs.rows(), k = b.evecs.cols();
  out.write(kBasisMagic, 8);
  out.write(reinterpret_cast<const char*>(&kBasisVersion), 4);
  out.write(reinterpret_cast<const char*>(&keylen), 4);
  out.write(key.data(), keylen);
  out.write(reinterpret_cast<const char*>(&n), 8);
  out.write(reinterpret_cast<const char*>(&k), 8);
  out.write(reinterpret_cast<const char*>(b.evals.data()), sizeof(double) * k);
  out.write(reinterpret_cast<const char*>(b.evecs.data()), sizeof(double) * n * k);
  atomic_write_string(file, out.str(), Durability::cache);
}

}  // namespace

std::string basis_cache_key(const Mesh& m, const ShapeOptions& o) {
  std::uint64_t h = hash_bytes(m.V.data(), sizeof(double) * m.V.size());
  h = hash_bytes(m.F.data(), sizeof(int) * m.F.size(), h);
  std::ostringstream key;
  key << "v" << kBasisVersion << "-" << hex(h) << "-n" << m.num_vertices() << "-k" << o.k << "-" << to_string(o.mass)
      << "-s" << o.eigs.shift;
  return key.str();
}

std::string default_cache_dir() {
  if (const char* d = std::getenv("GFM_CACHE_DIR"); d && *d) return d;
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) return (fs::path(x) / "gfm").string();
  if (const char* home = std::getenv("HOME"); home && *home) return (fs::path(home) / ".cache" / "gfm").string();
  return (fs::temp_directory_path() / "gfm-cache").string();
}

Shape make_shape(const Mesh& mesh, const ShapeOptions& options, const std::string& name) {
  Shape s;
  s.name = name;
  s.original_area = surface_area(mesh);
  s.mesh = normalize_unit_area(mesh, &s.scale);
  s.mass = mass_diagonal(s.mesh, options.mass);
  if (options.k >= s.mesh.num_vertices())
    throw InputError(name + ": k = " + std::to_string(options.k) + " eigenpairs requested but the mesh has only " +
                     std::to_string(s.mesh.num_vertices()) +
                     " vertices (lower --k-store, and ZoomOut's k1 with it, below the vertex count)");
  std::string file;
  const std::string key = basis_cache_key(s.mesh, options);
  if (!options.cache_dir.empty()) {
    std::error_code ec;
    fs::create_directories(options.cache_dir, ec);
    file = (fs::path(options.cache_dir) / ("basis-" + key + ".bin")).string();
    if (read_cached_basis(file, key, s.mesh.num_vertices(), options.k, s.basis)) {
      s.basis_from_cache = true;
      return s;
    }
  }
  const Eigen::SparseMatrix<double> W = cotangent_stiffness(s.mesh);
  try {
    s.basis = laplacian_eigs(W, s.mass, options.k, options.eigs);
  } catch (const NumericalError& e) {
    throw NumericalError(name + ": " + e.what());
  }
  if (!file.empty()) {
    try {
      write_cached_basis(file, key, s.basis);
    } catch (const std::exception&) {
      // An unwritable cache only costs time; the basis is still returned.
    }
  }
  return s;
}

Eigen::Matrix3d rotation_to_y_up(const std::string& axis) {
  Eigen::Matrix3d R;
  // Rows: the new x, y (= the given axis) and z, each a signed input axis; det R = +1.
  if (axis == "y") R << 1, 0, 0, 0, 1, 0, 0, 0, 1;
  else if (axis == "-y") R << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  else if (axis == "z") R << 1, 0, 0, 0, 0, 1, 0, -1, 0;
  else if (axis == "-z") R << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  else if (axis == "x") R << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  else if (axis == "-x") R << 0, 1, 0, -1, 0, 0, 0, 0, 1;
  else throw InputError("up axis '" + axis + "': expected x, y, z, -x, -y or -z");
  return R;
}

void turn_up(Shape& shape, const std::string& axis) {
  shape.mesh.V = shape.mesh.V * rotation_to_y_up(axis).transpose();  // exact: a signed permutation
}

Shape load_shape(const std::string& path, const ShapeOptions& options) {
  const Mesh mesh = read_mesh(path, options.policy);
  Shape s = make_shape(mesh, options, path);
  s.name = fs::path(path).stem().string();
  s.path = path;
  return s;
}

}  // namespace gfm
