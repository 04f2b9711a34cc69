#include "gfm/spectral/shape.h"

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <sstream>

#include "gfm/util/binary.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"

namespace gfm {

namespace fs = std::filesystem;

namespace {

constexpr char kBasisMagic[8] = {'G', 'F', 'M', 'B', 'A', 'S', 'I', 'S'};
// 2: the one-piece eigen-solve checks its count against the inertia; a basis of a symmetric
// mesh cached by version 1 can lack a copy of a repeated eigenvalue, so it is recomputed.
// 3: entries carry checksums of their header and payload and are little-endian on every
// host; keys hash the mesh with FNV-1a. Entries of earlier versions have other names (the
// version is part of the key), so they are not read: those bases are recomputed.
constexpr std::uint32_t kBasisVersion = 3;

// An entry, basis-<key>.bin (little-endian, util/binary.h):
//   magic "GFMBASIS", u32 version, u32 key length, the key, i64 #V, i64 k,
//   then the checksums of a sealed entry (payload bytes, FNV-1a of the payload, FNV-1a of
//   the header), then the payload: k eigenvalues and the #V x k eigenvectors (column by
//   column), as doubles.
enum class CacheRead { hit, absent, damaged };

CacheRead read_cached_basis(const std::string& file, const std::string& key, int nv, int k, Basis& out,
                            std::string& problem) {
  std::error_code ec;
  if (!fs::exists(file, ec)) return CacheRead::absent;
  try {
    const std::string bytes = read_file_bytes(file);
    BinaryReader in(bytes, file);
    const KeyedSizes sizes = read_keyed_entry(in, kBasisMagic, kBasisVersion, key, "basis");
    const std::int64_t n = sizes.size1, kk = sizes.size2;
    if (n != nv || kk != k)
      in.fail("holds " + std::to_string(kk) + " eigenpairs of " + std::to_string(n) + " vertices, expected " +
              std::to_string(k) + " of " + std::to_string(nv));
    if (in.remaining() != 8 * static_cast<std::size_t>(k) * (1 + static_cast<std::size_t>(nv)))
      in.fail("payload of " + std::to_string(in.remaining()) + " bytes, expected " +
              std::to_string(8 * static_cast<std::size_t>(k) * (1 + static_cast<std::size_t>(nv))));
    Basis b;
    b.evals.resize(k);
    b.evecs.resize(nv, k);
    in.f64s(b.evals.data(), static_cast<std::size_t>(k), "the eigenvalues");
    in.f64s(b.evecs.data(), static_cast<std::size_t>(nv) * static_cast<std::size_t>(k), "the eigenvectors");
    if (!b.evals.allFinite() || !b.evecs.allFinite()) in.fail("non-finite values in the basis");
    out = std::move(b);
    return CacheRead::hit;
  } catch (const InputError& e) {
    problem = e.what();
    return CacheRead::damaged;
  }
}

void write_cached_basis(const std::string& file, const std::string& key, const Basis& b) {
  BinaryWriter payload;
  payload.f64s(b.evals.data(), static_cast<std::size_t>(b.evals.size()));
  payload.f64s(b.evecs.data(), static_cast<std::size_t>(b.evecs.size()));
  atomic_write_string(file, keyed_entry(kBasisMagic, kBasisVersion, key, b.evecs.rows(), b.evecs.cols(), payload),
                      Durability::cache);
}

}  // namespace

std::string basis_cache_key(const Mesh& m, const ShapeOptions& o) {
  BinaryWriter mesh;
  mesh.f64s(m.V.data(), static_cast<std::size_t>(m.V.size()));
  mesh.i32s(m.F.data(), static_cast<std::size_t>(m.F.size()));
  std::ostringstream key;
  key << "v" << kBasisVersion << "-" << hex64(fnv1a64(mesh.str())) << "-n" << m.num_vertices() << "-k" << o.k << "-"
      << to_string(o.mass) << "-s" << o.eigs.shift;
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
  s.boundary = boundary_report(s.mesh, kNearBoundary);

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
    std::string problem;
    switch (read_cached_basis(file, key, s.mesh.num_vertices(), options.k, s.basis, problem)) {
      case CacheRead::hit:
        s.basis_from_cache = true;
        return s;
      case CacheRead::damaged:
        s.warnings.push_back(problem + "; the cached basis is ignored and recomputed");
        std::cerr << "warning: " << s.warnings.back() << "\n";
        break;
      case CacheRead::absent:
        break;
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
    } catch (const std::exception& e) {
      warn_cache_write_failure(e);  // an unwritable cache only costs time; the basis is still returned
    }
  }
  return s;
}

Eigen::Matrix3d rotation_to_y_up(const std::string& axis) {
  Eigen::Matrix3d R;
  // Rows: the new x, y (= the given axis) and z, each a signed input axis; det R = +1.
  if (axis == "y")
    R << 1, 0, 0, 0, 1, 0, 0, 0, 1;
  else if (axis == "-y")
    R << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  else if (axis == "z")
    R << 1, 0, 0, 0, 0, 1, 0, -1, 0;
  else if (axis == "-z")
    R << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  else if (axis == "x")
    R << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  else if (axis == "-x")
    R << 0, 1, 0, -1, 0, 0, 0, 0, 1;
  else
    throw InputError("up axis '" + axis + "': expected x, y, z, -x, -y or -z");
  return R;
}

void turn_up(Shape& shape, const std::string& axis) {
  shape.mesh.V = shape.mesh.V * rotation_to_y_up(axis).transpose();  // exact: a signed permutation
}

Shape load_shape(const std::string& path, const ShapeOptions& options) {
  MeshReport report;
  const Mesh mesh = read_mesh(path, options.policy, &report);
  Shape s = make_shape(mesh, options, path);
  s.name = fs::path(path).stem().string();
  s.path = path;
  s.input_to_vertex = std::move(report.input_to_vertex);
  for (const std::string& w : report.warnings) std::cerr << "warning: " << w << "\n";
  s.warnings.insert(s.warnings.begin(), report.warnings.begin(), report.warnings.end());
  return s;
}

}  // namespace gfm
