#include "gfm/mesh/primitives.h"
#include "gfm/util/error.h"

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <map>
#include <stdexcept>
#include <utility>
#include <vector>

namespace gfm {

Mesh icosphere(int levels, double radius) {
  if (levels < 0 || levels > 8) throw InputError("icosphere: levels must be in [0, 8]");
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> v = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                                    {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  std::vector<std::array<int, 3>> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                       {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                       {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                       {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (auto& p : v) p.normalize();
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      return mid[key] = static_cast<int>(v.size()) - 1;
    };
    std::vector<std::array<int, 3>> nf;
    nf.reserve(f.size() * 4);
    for (const auto& tri : f) {
      const int a = midpoint(tri[0], tri[1]), b = midpoint(tri[1], tri[2]), c = midpoint(tri[2], tri[0]);
      nf.push_back({tri[0], a, c});
      nf.push_back({tri[1], b, a});
      nf.push_back({tri[2], c, b});
      nf.push_back({a, b, c});
    }
    f.swap(nf);
  }
  Mesh m;
  m.V.resize(static_cast<int>(v.size()), 3);
  for (size_t i = 0; i < v.size(); ++i) m.V.row(static_cast<int>(i)) = radius * v[i].transpose();
  m.F.resize(static_cast<int>(f.size()), 3);
  for (size_t i = 0; i < f.size(); ++i)
    for (int c = 0; c < 3; ++c) m.F(static_cast<int>(i), c) = f[i][c];
  return m;
}

Mesh grid_rectangle(int nx, int ny, double width, double height) {
  if (nx < 1 || ny < 1) throw InputError("grid_rectangle: need at least one cell per side");
  Mesh m;
  m.V.resize((nx + 1) * (ny + 1), 3);
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) m.V.row(j * (nx + 1) + i) << width * i / nx, height * j / ny, 0.0;
  m.F.resize(2 * nx * ny, 3);
  int f = 0;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const int a = j * (nx + 1) + i, b = a + 1, c = a + nx + 1, d = c + 1;
      if ((i + j) % 2 == 0) {
        m.F.row(f++) << a, b, d;
        m.F.row(f++) << a, d, c;
      } else {
        m.F.row(f++) << a, b, c;
        m.F.row(f++) << b, d, c;
      }
    }
  return m;
}

Mesh permute_vertices(const Mesh& mesh, const Eigen::VectorXi& perm) {
  if (perm.size() != mesh.V.rows()) throw InputError("permute_vertices: perm needs one entry per vertex");
  Eigen::VectorXi inv = Eigen::VectorXi::Constant(perm.size(), -1);
  for (int i = 0; i < perm.size(); ++i) {
    if (perm(i) < 0 || perm(i) >= perm.size() || inv(perm(i)) != -1)
      throw InputError("permute_vertices: not a permutation");
    inv(perm(i)) = i;
  }
  Mesh out;
  out.V.resize(mesh.V.rows(), 3);
  for (int i = 0; i < perm.size(); ++i) out.V.row(i) = mesh.V.row(perm(i));
  out.F.resize(mesh.F.rows(), 3);
  for (int f = 0; f < mesh.F.rows(); ++f)
    for (int c = 0; c < 3; ++c) out.F(f, c) = inv(mesh.F(f, c));
  return out;
}

}  // namespace gfm
