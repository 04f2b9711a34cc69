// Helpers shared by the tests: temporary folders, small files, the optional dataset path.
#pragma once

#include <gtest/gtest.h>

#include <Eigen/Core>

#include <sys/wait.h>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <sstream>
#include <string>
#include <vector>

// GFM_TEST_UNDER_ASAN: compiled with AddressSanitizer (GCC defines __SANITIZE_ADDRESS__,
// clang answers __has_feature).
#if defined(__SANITIZE_ADDRESS__)
#define GFM_TEST_UNDER_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define GFM_TEST_UNDER_ASAN 1
#endif
#endif

namespace gfm::test {

// A fresh folder under the system temp dir, removed at destruction.
struct TempDir {
  std::filesystem::path path;
  TempDir() {
    std::random_device rd;
    path = std::filesystem::temp_directory_path() / ("gfm-test-" + std::to_string(rd()) + std::to_string(rd()));
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
  std::string write(const std::string& name, const std::string& contents) const {
    std::ofstream(file(name), std::ios::binary) << contents;
    return file(name);
  }
};

// Damages a file in place: flips bit `bit` of its byte at `offset` (a cache entry's test).
inline void flip_bit(const std::string& path, std::size_t offset, int bit) {
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  ASSERT_LT(offset, bytes.size()) << path;
  bytes[offset] = static_cast<char>(bytes[offset] ^ (1 << bit));
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

#ifdef GFM_APP_DIR
// The tools as a user runs them. app(name): the path of a built tool. run(cmd, dir): runs a
// command line with its stdout and stderr in dir/stdout.txt and dir/stderr.txt, and returns
// its exit code (-1 if it did not exit normally). slurp(path): a file's contents.
inline std::string app(const std::string& name) { return std::string(GFM_APP_DIR) + "/" + name; }
inline std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}
inline int run(const std::string& cmd, const TempDir& dir) {
  const std::string full = cmd + " >" + dir.file("stdout.txt") + " 2>" + dir.file("stderr.txt");
  const int status = std::system(full.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}
#endif

// FAUST_r root: $GFM_FAUST_R, else ../shared/data/FAUST_r beside the repository; "" if absent.
inline std::string faust_r_root() {
  std::string root;
  if (const char* e = std::getenv("GFM_FAUST_R"); e && *e)
    root = e;
  else
    root = std::string(GFM_SHARED_DATA) + "/FAUST_r";
  return std::filesystem::exists(root + "/off") ? root : std::string();
}

// Equal sizes and entries (Eigen's == asserts on a size mismatch instead of failing).
template <class A, class B>
::testing::AssertionResult same(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols())
    return ::testing::AssertionFailure() << a.rows() << " by " << a.cols() << " vs " << b.rows() << " by " << b.cols();
  if (a != b) return ::testing::AssertionFailure() << "entries differ";
  return ::testing::AssertionSuccess();
}

// A number as a part of a parameterized test's name, which takes letters, digits and '_'
// only: 0.001 -> "0p001", -2 -> "m2", 1e-08 -> "1em08".
inline std::string param_name(double v) {
  std::ostringstream s;
  s << v;
  std::string out;
  for (char c : s.str()) out += c == '.' ? "p" : c == '-' ? "m" : c == '+' ? "" : std::string(1, c);
  return out;
}

#define GFM_REQUIRE_FAUST_R(root)                       \
  const std::string root = ::gfm::test::faust_r_root(); \
  if (root.empty()) GTEST_SKIP() << "FAUST_r not found (set GFM_FAUST_R to its folder)"

}  // namespace gfm::test

#include "gfm/mesh/primitives.h"

namespace gfm::test {

// An icosphere pushed in and out by a smooth function with no symmetry, so that the
// Laplacian spectrum has no repeated eigenvalues and intrinsic matching has one answer.
inline Mesh bumpy_sphere(int levels) {
  Mesh m = icosphere(levels);
  for (int i = 0; i < m.num_vertices(); ++i) {
    const Eigen::Vector3d p = m.V.row(i);
    const double r = 1.0 + 0.25 * std::sin(2.0 * p.x() + 0.5) * std::cos(1.5 * p.y()) + 0.2 * p.z() * p.z() * p.x() +
                     0.15 * std::exp(-4.0 * (p - Eigen::Vector3d(0.3, 0.8, 0.5)).squaredNorm());
    m.V.row(i) = (p * r).transpose();
    m.V(i, 0) *= 1.4;  // elongate: break near-degeneracies further
  }
  return m;
}

// A bumpy nx by ny grid (a disc with no symmetry) cut along the grid line x = column from
// row `from` to row `to`: the vertices strictly inside the cut are duplicated (appended after
// the grid's, in row order) and the triangles right of the line use the copies, as a UV seam
// leaves a surface. *copied receives the grid vertex each copy duplicates.
inline Mesh slit_grid(int nx, int ny, int column, int from, int to, Mesh* whole = nullptr,
                      std::vector<int>* copied = nullptr) {
  Mesh m = grid_rectangle(nx, ny, 1.0, double(ny) / nx);
  for (int i = 0; i < m.num_vertices(); ++i)
    m.V(i, 2) = 0.08 * std::sin(7.0 * m.V(i, 0) + 1.0) * std::cos(5.0 * m.V(i, 1)) + 0.05 * m.V(i, 0) * m.V(i, 1);
  if (whole) *whole = m;
  const int n = m.num_vertices();
  std::vector<int> copy_of(static_cast<std::size_t>(n), -1), src;
  for (int j = from + 1; j < to; ++j) {
    const int v = j * (nx + 1) + column;
    copy_of[static_cast<std::size_t>(v)] = n + static_cast<int>(src.size());
    src.push_back(v);
  }
  Mesh out = m;
  out.V.conservativeResize(n + static_cast<int>(src.size()), 3);
  for (std::size_t c = 0; c < src.size(); ++c) out.V.row(n + static_cast<int>(c)) = m.V.row(src[c]);
  const double x = double(column) / nx;
  for (int f = 0; f < m.num_faces(); ++f) {
    const double cx = (m.V(m.F(f, 0), 0) + m.V(m.F(f, 1), 0) + m.V(m.F(f, 2), 0)) / 3;
    if (cx < x) continue;
    for (int c = 0; c < 3; ++c)
      if (copy_of[static_cast<std::size_t>(m.F(f, c))] >= 0) out.F(f, c) = copy_of[static_cast<std::size_t>(m.F(f, c))];
  }
  if (copied) *copied = src;
  return out;
}

// Writes a mesh as OBJ with every coordinate exact (17 significant digits).
inline void write_exact_obj(const std::string& path, const Mesh& m) {
  std::ofstream out(path);
  out.precision(17);
  for (int i = 0; i < m.num_vertices(); ++i) out << "v " << m.V(i, 0) << " " << m.V(i, 1) << " " << m.V(i, 2) << "\n";
  for (int f = 0; f < m.num_faces(); ++f)
    out << "f " << m.F(f, 0) + 1 << " " << m.F(f, 1) + 1 << " " << m.F(f, 2) + 1 << "\n";
}

// A random permutation of 0..n-1 from a fixed seed.
inline Eigen::VectorXi random_permutation(int n, unsigned seed) {
  Eigen::VectorXi p(n);
  for (int i = 0; i < n; ++i) p(i) = i;
  std::mt19937 rng(seed);
  std::shuffle(p.data(), p.data() + n, rng);
  return p;
}

}  // namespace gfm::test

#include "gfm/spectral/shape.h"

namespace gfm::test {
// Default shape options with k eigenpairs.
inline ShapeOptions with_k(int k) {
  ShapeOptions o;
  o.k = k;
  return o;
}
}  // namespace gfm::test
