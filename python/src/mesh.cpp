// gfm.Mesh and what makes or reads one: files (mesh.h), numpy arrays, the primitives
// (primitives.h), the synthetic families (synth.h), and the correspondence files
// (correspondence.h).
#include <sstream>

#include "bindings.h"
#include "gfm/data/correspondence.h"
#include "gfm/data/synth.h"
#include "gfm/mesh/primitives.h"
#include "gfm/util/error.h"

namespace gfm::python {

namespace {

// V (n by 3, any real dtype) and F (m by 3, any integer dtype) as a mesh, validated with the
// checks read_mesh applies (`name` in the messages) unless check is false.
Mesh mesh_from_arrays(const py::handle& vertices, const py::handle& faces, const MeshCheckPolicy& policy, bool check,
                      const std::string& name) {
  const auto V = py::array_t<double, py::array::f_style | py::array::forcecast>::ensure(vertices);
  if (!V || V.ndim() != 2 || V.shape(1) != 3)
    throw InputError(name + ": vertices: expected an n by 3 array of coordinates");
  Mesh mesh;
  mesh.V = Eigen::Map<const Eigen::MatrixXd>(V.data(), V.shape(0), 3);
  mesh.F = index_matrix(faces, 3, static_cast<int>(V.shape(0)), name + ": faces");
  if (check) check_mesh(mesh, policy, name);
  return mesh;
}

std::string mesh_repr(const Mesh& m) {
  std::ostringstream s;
  s << "gfm.Mesh(" << m.num_vertices() << " vertices, " << m.num_faces() << " faces)";
  return s.str();
}

// gfm-synth's options, in the order of SynthOptions.
SynthOptions synth_options(int num_shapes, int num_test, int base_levels, double edge_length, int num_samples,
                           double bend, double twist, const std::string& pose, unsigned seed) {
  SynthOptions o;
  o.num_shapes = num_shapes;
  o.num_test = num_test;
  o.base_levels = base_levels;
  o.edge_length = edge_length;
  o.num_samples = num_samples;
  o.bend = bend;
  o.twist = twist;
  o.pose = pose;
  o.seed = seed;
  return o;
}

}  // namespace

void bind_mesh(py::module_& m) {
  const SynthOptions sd;  // the defaults of both synth functions
  py::class_<Mesh>(m, "Mesh",
                   "A triangle mesh: vertices (n by 3, float64) and faces (m by 3, int32, 0-based, "
                   "counter-clockwise seen from outside). Immutable: its arrays are read-only views.")
      .def(py::init([](const py::handle& vertices, const py::handle& faces, bool check, bool allow_degenerate,
                       bool allow_unreferenced, bool allow_non_manifold, bool allow_components,
                       const std::string& name) {
             return mesh_from_arrays(
                 vertices, faces,
                 mesh_policy(true, allow_components, allow_non_manifold, allow_degenerate, allow_unreferenced), check,
                 name);
           }),
           py::arg("vertices"), py::arg("faces"), py::kw_only(), py::arg("check") = true,
           py::arg("allow_degenerate") = false, py::arg("allow_unreferenced") = false,
           py::arg("allow_non_manifold") = false, py::arg("allow_components") = false, py::arg("name") = "mesh",
           "A mesh from numpy arrays (copied), validated as read_mesh validates a file (check=False: not at all); "
           "`name` is what error messages call it.")
      .def_property_readonly(
          "vertices", [](const Mesh& mesh) -> const Eigen::MatrixXd& { return mesh.V; }, "n by 3, float64 (a view)")
      .def_property_readonly(
          "faces", [](const Mesh& mesh) -> const Eigen::MatrixXi& { return mesh.F; }, "m by 3, int32 (a view)")
      .def_property_readonly("num_vertices", &Mesh::num_vertices)
      .def_property_readonly("num_faces", &Mesh::num_faces)
      .def("surface_area", &surface_area)
      .def(
          "normalized", [](const Mesh& mesh) { return normalize_unit_area(mesh); },
          "A copy translated to a vertex mean of 0 and scaled to a total area of 1, as every Shape is.")
      .def(
          "write",
          [](const Mesh& mesh, const std::filesystem::path& path, const std::optional<Eigen::MatrixXd>& colors) {
            py::gil_scoped_release release;
            write_mesh(path.string(), mesh, colors ? *colors : Eigen::MatrixXd());
          },
          py::arg("path"), py::arg("colors") = py::none(),
          "Writes OFF or PLY (by the extension), atomically; colors: None or n by 3 in [0, 1] (PLY).")
      .def("__repr__", &mesh_repr);

  m.def(
      "read_mesh",
      [](const std::filesystem::path& path, bool triangulate, bool allow_components, bool allow_non_manifold,
         bool allow_degenerate, bool allow_unreferenced) {
        py::gil_scoped_release release;
        return read_mesh(path.string(), mesh_policy(triangulate, allow_components, allow_non_manifold, allow_degenerate,
                                                    allow_unreferenced));
      },
      py::arg("path"), py::kw_only(), py::arg("triangulate") = true, py::arg("allow_components") = false,
      py::arg("allow_non_manifold") = false, py::arg("allow_degenerate") = false, py::arg("allow_unreferenced") = false,
      "Reads .off, .obj, .ply or .stl (coordinates as stored) and validates the mesh; a missing, malformed or "
      "refused file raises gfm.InputError (a ValueError) naming the file.");
  m.def("icosphere", &icosphere, py::arg("levels"), py::arg("radius") = 1.0,
        "An icosahedron subdivided `levels` times, on the sphere of that radius (10 * 4**levels + 2 vertices).");
  m.def("grid_rectangle", &grid_rectangle, py::arg("nx"), py::arg("ny"), py::arg("width") = 1.0,
        py::arg("height") = 1.0, "The rectangle [0, width] x [0, height] (z = 0), nx by ny cells of two triangles.");
  m.def(
      "permute_vertices",
      [](const Mesh& mesh, const py::handle& perm) {
        const Eigen::VectorXi p = index_vector(perm, mesh.num_vertices(), "permute_vertices: perm");
        if (p.size() != mesh.num_vertices())
          throw InputError("permute_vertices: perm has " + std::to_string(p.size()) + " entries for " +
                           std::to_string(mesh.num_vertices()) + " vertices");
        return permute_vertices(mesh, p);
      },
      py::arg("mesh"), py::arg("perm"), "The mesh renumbered: new vertex i is old vertex perm[i]; the faces follow.");
  m.def("synth_base_shape", &synth_base_shape, py::arg("levels") = 5,
        "The asymmetric base shape of the synthetic families (unit area; 10 * 4**levels + 2 vertices).");
  m.def(
      "synth_family",
      [](int num_shapes, int num_test, int base_levels, double edge_length, int num_samples, double bend, double twist,
         const std::string& pose, unsigned seed) {
        const SynthOptions o =
            synth_options(num_shapes, num_test, base_levels, edge_length, num_samples, bend, twist, pose, seed);
        std::vector<SynthShape> shapes;
        {
          py::gil_scoped_release release;
          shapes = make_synth_family(o);
        }
        py::list out;
        for (SynthShape& s : shapes) {
          Eigen::VectorXi vts =
              Eigen::Map<const Eigen::VectorXi>(s.vts.data(), static_cast<Eigen::Index>(s.vts.size()));
          out.append(py::make_tuple(s.name, std::move(s.mesh), std::move(vts)));
        }
        return out;
      },
      py::kw_only(), py::arg("num_shapes") = sd.num_shapes, py::arg("num_test") = sd.num_test,
      py::arg("base_levels") = sd.base_levels, py::arg("edge_length") = sd.edge_length,
      py::arg("num_samples") = sd.num_samples, py::arg("bend") = sd.bend, py::arg("twist") = sd.twist,
      py::arg("pose") = sd.pose, py::arg("seed") = sd.seed,
      "A synthetic near-isometric family (gfm-synth): a list of (name, Mesh, vts), vts the 0-based vertex of each "
      "ground-truth sample (line l of every shape's vts corresponds).");
  m.def(
      "write_synth_dataset",
      [](const std::filesystem::path& root, int num_shapes, int num_test, int base_levels, double edge_length,
         int num_samples, double bend, double twist, const std::string& pose, unsigned seed) {
        const SynthOptions o =
            synth_options(num_shapes, num_test, base_levels, edge_length, num_samples, bend, twist, pose, seed);
        py::gil_scoped_release release;
        write_synth_dataset(root.string(), make_synth_family(o), o.num_test);
      },
      py::arg("root"), py::kw_only(), py::arg("num_shapes") = sd.num_shapes, py::arg("num_test") = sd.num_test,
      py::arg("base_levels") = sd.base_levels, py::arg("edge_length") = sd.edge_length,
      py::arg("num_samples") = sd.num_samples, py::arg("bend") = sd.bend, py::arg("twist") = sd.twist,
      py::arg("pose") = sd.pose, py::arg("seed") = sd.seed,
      "Makes a synthetic family and writes it in the FAUST_r layout under root (off/, corres/ with 1-based .vts, "
      "splits/), as gfm-synth does.");

  m.def(
      "read_map",
      [](const std::filesystem::path& path, int expected_size, int target_vertices) {
        return read_map(path.string(), expected_size, target_vertices);
      },
      py::arg("path"), py::arg("expected_size") = 0, py::arg("target_vertices") = 0,
      "A point map file (gfm-match's OUTPUT): line i holds the 0-based target vertex of source vertex i. "
      "expected_size > 0 checks the line count, target_vertices > 0 the range.");
  m.def(
      "write_map",
      [](const std::filesystem::path& path, const py::handle& map) {
        write_map(path.string(), index_vector(map, 0, "write_map: map"));
      },
      py::arg("path"), py::arg("map"),
      "Writes a point map as gfm-match does (one 0-based index per line), atomically.");
  m.def(
      "read_vts",
      [](const std::filesystem::path& path, int num_vertices) { return read_vts(path.string(), num_vertices); },
      py::arg("path"), py::arg("num_vertices") = 0,
      "A FAUST_r ground-truth file (.vts, 1-based on disk), returned 0-based; num_vertices > 0 checks the range.");
  m.def(
      "read_matrix", [](const std::filesystem::path& path) { return read_matrix(path.string()); }, py::arg("path"),
      "A dense matrix as text (gfm-match --fmap).");
  m.def(
      "write_matrix",
      [](const std::filesystem::path& path, const Eigen::MatrixXd& M) { write_matrix(path.string(), M); },
      py::arg("path"), py::arg("matrix"), "Writes a dense matrix as text (one row per line), atomically.");
}

}  // namespace gfm::python
