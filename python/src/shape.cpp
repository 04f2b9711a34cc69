// gfm.Shape: the unit-area mesh, its mass and its Laplacian basis (spectral/shape.h), and
// the descriptors computed from the basis (spectral/descriptors.h, match/pipeline.h).
#include <sstream>

#include "bindings.h"
#include "gfm/match/pipeline.h"
#include "gfm/spectral/descriptors.h"
#include "gfm/util/names.h"

namespace gfm::python {

namespace {

std::string shape_repr(const Shape& s) {
  std::ostringstream o;
  o << "gfm.Shape('" << s.label() << "', " << s.num_vertices() << " vertices, basis of " << s.basis.size() << ")";
  return o.str();
}

}  // namespace

void bind_shape(py::module_& m) {
  py::class_<Shape>(m, "Shape",
                    "A shape ready for spectral work, as the tools make one: the mesh normalized to a vertex mean "
                    "of 0 and an area of 1, its mass (diagonal of M) and the k smallest eigenpairs of "
                    "W phi = lambda M phi (W the cotangent stiffness, positive semi-definite), M-orthonormal. "
                    "Immutable: its arrays are read-only views.")
      .def(py::init([](const py::handle& source, int k, const std::string& mass,
                       const std::optional<std::string>& cache_dir, bool cache, bool triangulate, bool allow_components,
                       bool allow_non_manifold, const std::string& up, int threads) -> Shape {
             const ShapeInput in = shape_input(source, "mesh");
             const ShapeOptions o = shape_options(k, mass, cache_dir, cache,
                                                  mesh_policy(triangulate, allow_components, allow_non_manifold));
             py::gil_scoped_release release;
             const ThreadCount use(threads);
             std::optional<Shape> made;
             const Shape& s = resolve_shape(in, o, up, made);
             if (made) return std::move(*made);
             return s;
           }),
           py::arg("source"), py::kw_only(), py::arg("k") = ShapeOptions().k, py::arg("mass") = "lumped",
           py::arg("cache_dir") = py::none(), py::arg("cache") = true, py::arg("triangulate") = true,
           py::arg("allow_components") = false, py::arg("allow_non_manifold") = false, py::arg("up") = "y",
           py::arg("threads") = 0,
           "A shape from a mesh file (path), a gfm.Mesh, or a copy of a gfm.Shape; k eigenpairs (gfm-match "
           "--k-store), mass 'lumped' or 'voronoi', bases cached in cache_dir (None: gfm.default_cache_dir(); "
           "cache=False: no cache), turned so that `up` (x, y, z, -x, -y, -z) points along +y.")
      .def_readonly("name", &Shape::name, "The file's stem, or 'mesh' for a shape made from a Mesh.")
      .def_readonly("path", &Shape::path, "The file it was read from ('' otherwise).")
      .def_readonly("mesh", &Shape::mesh, "The normalized mesh (vertex mean 0, area 1).")
      .def_readonly("scale", &Shape::scale, "mesh.vertices = (original vertices - their mean) * scale.")
      .def_readonly("original_area", &Shape::original_area)
      .def_property_readonly(
          "mass", [](const Shape& s) -> const Eigen::VectorXd& { return s.mass; },
          "Diagonal of the mass matrix M (n), summing to 1 (a view).")
      .def_property_readonly(
          "eigenvalues", [](const Shape& s) -> const Eigen::VectorXd& { return s.basis.evals; },
          "The k eigenvalues, ascending, the first ~0 (a view). On the unit-area mesh: multiply by "
          "scale**2 for those of the mesh as given.")
      .def_property_readonly(
          "eigenvectors", [](const Shape& s) -> const Eigen::MatrixXd& { return s.basis.evecs; },
          "n by k, M-orthonormal (Phi^T M Phi = I), each column's largest entry positive (a view).")
      .def_readonly("basis_from_cache", &Shape::basis_from_cache)
      .def_readonly("warnings", &Shape::warnings)
      .def_property_readonly(
          "boundary",
          [](const Shape& s) {
            return py::dict(py::arg("loops") = s.boundary.loops, py::arg("length") = s.boundary.length,
                            py::arg("near_area") = s.boundary.near_area);
          },
          "The normalized mesh's boundary: {'loops', 'length', 'near_area'} (the fraction of the area within 0.05 "
          "of it along the edges); zeros for a closed surface.")
      .def_property_readonly(
          "input_to_vertex", [](const Shape& s) -> const Eigen::VectorXi& { return s.input_to_vertex; },
          "For a shape read from a file whose seams were welded: the vertex each of the file's vertices became "
          "(empty: the file's ids are the mesh's).")
      .def_property_readonly("num_vertices", &Shape::num_vertices)
      .def_property_readonly(
          "k", [](const Shape& s) { return s.basis.size(); }, "The number of eigenpairs.")
      .def(
          "wks",
          [](const Shape& s, int num_energies, int num_eigs, double variance) {
            py::gil_scoped_release release;
            return wave_kernel_signature(s.basis, num_energies, num_eigs, variance);
          },
          py::arg("num_energies") = 100, py::arg("num_eigs") = 0, py::arg("variance") = 6.0,
          "Wave kernel signature, n by num_energies, from the first num_eigs eigenpairs (0: all).")
      .def(
          "hks",
          [](const Shape& s, int num_times, int num_eigs) {
            py::gil_scoped_release release;
            return heat_kernel_signature(s.basis, num_times, num_eigs);
          },
          py::arg("num_times") = 100, py::arg("num_eigs") = 0,
          "Heat kernel signature, n by num_times, from the first num_eigs eigenpairs (0: all).")
      .def(
          "descriptors",
          [](const Shape& s, const std::string& descriptors, int num_descriptors, int descriptor_eigs) {
            MatchOptions o;
            o.descriptors = enum_parse<DescriptorType>(descriptors);
            o.num_descriptors = num_descriptors;
            o.descriptor_eigs = descriptor_eigs;
            py::gil_scoped_release release;
            return pipeline_descriptors(s, o);
          },
          py::arg("descriptors") = "wks", py::arg("num_descriptors") = MatchOptions().num_descriptors,
          py::arg("descriptor_eigs") = MatchOptions().descriptor_eigs,
          "The descriptors gfm.match uses (wks, hks or wks+hks; columns of unit M-norm), n by d.")
      .def(
          "turned_up",
          [](const Shape& s, const std::string& axis) {
            Shape t = s;
            turn_up(t, axis);
            return t;
          },
          py::arg("axis"), "A copy turned so that `axis` (x, y, z, -x, -y, -z) points along +y; same mass and basis.")
      .def("__repr__", &shape_repr);
}

}  // namespace gfm::python
