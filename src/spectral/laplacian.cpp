#include "gfm/spectral/laplacian.h"

#include <Eigen/Geometry>

#include <vector>

#include "gfm/util/error.h"

namespace gfm {

Eigen::SparseMatrix<double> cotangent_stiffness(const Mesh& mesh) {
  const int nv = mesh.num_vertices();
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(static_cast<size_t>(mesh.num_faces()) * 12);
  for (int f = 0; f < mesh.num_faces(); ++f) {
    for (int c = 0; c < 3; ++c) {
      // Corner k = (c+2)%3 is opposite the edge (i, j).
      const int i = mesh.F(f, c), j = mesh.F(f, (c + 1) % 3), k = mesh.F(f, (c + 2) % 3);
      const Eigen::Vector3d a = mesh.V.row(i) - mesh.V.row(k);
      const Eigen::Vector3d b = mesh.V.row(j) - mesh.V.row(k);
      const double cot = a.dot(b) / a.cross(b).norm();
      const double w = 0.5 * cot;
      trip.emplace_back(i, j, -w);
      trip.emplace_back(j, i, -w);
      trip.emplace_back(i, i, w);
      trip.emplace_back(j, j, w);
    }
  }
  Eigen::SparseMatrix<double> W(nv, nv);
  W.setFromTriplets(trip.begin(), trip.end());
  return W;
}

Eigen::VectorXd mass_diagonal(const Mesh& mesh, MassType type) {
  Eigen::VectorXd m = Eigen::VectorXd::Zero(mesh.num_vertices());
  for (int f = 0; f < mesh.num_faces(); ++f) {
    Eigen::Vector3d p[3];
    for (int c = 0; c < 3; ++c) p[c] = mesh.V.row(mesh.F(f, c));
    const double area = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).norm();
    if (type == MassType::Lumped) {
      for (int c = 0; c < 3; ++c) m(mesh.F(f, c)) += area / 3.0;
      continue;
    }
    // Mixed Voronoi: the Voronoi region for non-obtuse triangles, else the barycentric-like split.
    int obtuse = -1;
    for (int c = 0; c < 3; ++c)
      if ((p[(c + 1) % 3] - p[c]).dot(p[(c + 2) % 3] - p[c]) < 0) obtuse = c;
    for (int c = 0; c < 3; ++c) {
      double share;
      if (obtuse < 0) {
        const Eigen::Vector3d& pi = p[c];
        const Eigen::Vector3d& pj = p[(c + 1) % 3];
        const Eigen::Vector3d& pk = p[(c + 2) % 3];
        auto cot_at = [](const Eigen::Vector3d& apex, const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
          const Eigen::Vector3d a = u - apex, b = v - apex;
          return a.dot(b) / a.cross(b).norm();
        };
        share = ((pj - pi).squaredNorm() * cot_at(pk, pi, pj) + (pk - pi).squaredNorm() * cot_at(pj, pi, pk)) / 8.0;
      } else {
        share = (c == obtuse) ? area / 2.0 : area / 4.0;
      }
      m(mesh.F(f, c)) += share;
    }
  }
  return m;
}

const char* to_string(MassType type) { return enum_name(type); }

MassType mass_type_from_string(const std::string& name) { return enum_parse<MassType>(name); }

}  // namespace gfm
