#include "gfm/data/remeshed.h"

#include <cstring>
#include <filesystem>
#include <iostream>
#include <sstream>

#include "gfm/mesh/remesh.h"
#include "gfm/spatial/nearest_neighbors.h"
#include "gfm/util/binary.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"

namespace gfm {

namespace fs = std::filesystem;

namespace {

constexpr char kRemeshMagic[8] = {'G', 'F', 'M', 'R', 'E', 'M', 'S', 'H'};
constexpr std::uint32_t kRemeshVersion = 1;

// An entry, remesh-<key>.bin (little-endian, util/binary.h):
//   magic "GFMREMSH", u32 version, u32 key length, the key, i64 #V, i64 #F,
//   the checksums of a sealed entry, then the payload: #V x 3 vertex coordinates (row by
//   row, as doubles) and #F x 3 corners (row by row, as i32).
bool read_cached_remesh(const std::string& file, const std::string& key, Mesh& out, std::string& problem) {
  try {
    const std::string bytes = read_file_bytes(file);
    BinaryReader in(bytes, file);
    const KeyedSizes sizes = read_keyed_entry(in, kRemeshMagic, kRemeshVersion, key, "re-meshing");
    const std::int64_t nv = sizes.size1, nf = sizes.size2;
    if (nv < 3 || nf < 1 || nv > (1 << 28) || nf > (1 << 29)) in.fail("implausible sizes in the header");
    const std::size_t expect = static_cast<std::size_t>(nv) * 3 * 8 + static_cast<std::size_t>(nf) * 3 * 4;
    if (in.remaining() != expect)
      in.fail("payload of " + std::to_string(in.remaining()) + " bytes, expected " + std::to_string(expect));
    Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> V(nv, 3);
    Eigen::Matrix<std::int32_t, Eigen::Dynamic, 3, Eigen::RowMajor> F(nf, 3);
    in.f64s(V.data(), static_cast<std::size_t>(V.size()), "the vertices");
    in.i32s(F.data(), static_cast<std::size_t>(F.size()), "the faces");
    if (!V.allFinite()) in.fail("non-finite vertex coordinates");
    if (F.minCoeff() < 0 || F.maxCoeff() >= nv) in.fail("a face corner out of range");
    out.V = V;
    out.F = F.cast<int>();
    return true;
  } catch (const InputError& e) {
    problem = e.what();
    return false;
  }
}

void write_cached_remesh(const std::string& file, const std::string& key, const Mesh& m) {
  BinaryWriter payload;
  const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> V = m.V;
  const Eigen::Matrix<std::int32_t, Eigen::Dynamic, 3, Eigen::RowMajor> F = m.F.cast<std::int32_t>();
  payload.f64s(V.data(), static_cast<std::size_t>(V.size()));
  payload.i32s(F.data(), static_cast<std::size_t>(F.size()));
  atomic_write_string(file, keyed_entry(kRemeshMagic, kRemeshVersion, key, m.V.rows(), m.F.rows(), payload),
                      Durability::cache);
}

}  // namespace

std::string remesh_cache_key(const Mesh& m, double edge_length, int iterations) {
  BinaryWriter mesh;
  mesh.f64s(m.V.data(), static_cast<std::size_t>(m.V.size()));
  mesh.i32s(m.F.data(), static_cast<std::size_t>(m.F.size()));
  BinaryWriter edge;
  edge.f64(edge_length);
  std::ostringstream key;
  key << "v" << kRemeshVersion << "-" << hex64(fnv1a64(mesh.str())) << "-n" << m.num_vertices() << "-e"
      << hex64(fnv1a64(edge.str())) << "-i" << iterations << "-cgal" << remesh_library_version();
  return key.str();
}

RemeshedCopy remeshed_copy(const Mesh& mesh, const Eigen::VectorXi& vts, double edge_length, int iterations,
                           const std::string& cache_dir, const std::string& name) {
  if (vts.size() > 0 && (vts.minCoeff() < 0 || vts.maxCoeff() >= mesh.num_vertices()))
    throw InputError(name + ": a ground-truth vertex is out of range (the mesh has " +
                     std::to_string(mesh.num_vertices()) + " vertices)");
  RemeshedCopy copy;
  std::string file, key;
  bool have = false;
  if (!cache_dir.empty()) {
    key = remesh_cache_key(mesh, edge_length, iterations);
    std::error_code ec;
    fs::create_directories(cache_dir, ec);
    file = (fs::path(cache_dir) / ("remesh-" + key + ".bin")).string();
    if (fs::exists(file, ec)) {
      std::string problem;
      have = read_cached_remesh(file, key, copy.mesh, problem);
      if (!have) {
        copy.warnings.push_back(problem + "; the cached re-meshing is ignored and recomputed");
        std::cerr << "warning: " << copy.warnings.back() << "\n";
      }
    }
  }
  copy.from_cache = have;
  if (!have) {
    copy.mesh = remesh_isotropic(mesh, edge_length, iterations, name);
    if (!file.empty()) {
      try {
        write_cached_remesh(file, key, copy.mesh);
      } catch (const std::exception& e) {
        warn_cache_write_failure(e);  // an unwritable cache only costs time
      }
    }
  }
  Eigen::MatrixXd points(vts.size(), 3);
  for (Eigen::Index l = 0; l < vts.size(); ++l) points.row(l) = mesh.V.row(vts(l));
  copy.vts = nearest_neighbors(copy.mesh.V, points);
  return copy;
}

}  // namespace gfm
