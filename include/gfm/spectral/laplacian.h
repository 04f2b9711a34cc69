// Cotangent stiffness and mass matrices of a triangle mesh (the weak-form Laplacian).
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <string>

#include "gfm/mesh/mesh.h"
#include "gfm/util/names.h"

namespace gfm {

enum class MassType { Lumped, MixedVoronoi };

template <>
struct EnumNames<MassType> {
  static constexpr const char* what = "mass matrix type";
  static constexpr EnumName<MassType> values[] = {{MassType::Lumped, "lumped"}, {MassType::MixedVoronoi, "voronoi"}};
};

// Stiffness W (#V by #V, symmetric positive semi-definite, W * 1 = 0):
// W_ij = -0.5 (cot a_ij + cot b_ij) for an edge ij with opposite angles a_ij, b_ij,
// W_ii = -sum_j W_ij. Boundary edges have a single opposite angle.
Eigen::SparseMatrix<double> cotangent_stiffness(const Mesh& mesh);

// Diagonal of the mass matrix M (#V):
//   Lumped:       one third of the area of every incident triangle;
//   MixedVoronoi: Meyer et al. 2003 (Voronoi areas, with the obtuse-triangle rule).
// Both sum to the total surface area.
Eigen::VectorXd mass_diagonal(const Mesh& mesh, MassType type = MassType::Lumped);

const char* to_string(MassType type);                     // "lumped" | "voronoi"
MassType mass_type_from_string(const std::string& name);  // throws InputError for another name

}  // namespace gfm
