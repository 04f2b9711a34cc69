// gfm.geodesic_error: the evaluation protocol of one map (eval/evaluate.h), as gfm-eval pair
// measures it: errors on the unit-area target, in fractions of sqrt(area) (x100 in tables).
#include <memory>

#include "bindings.h"
#include "gfm/eval/evaluate.h"
#include "gfm/util/error.h"
#include "gfm/util/names.h"

namespace gfm::python {

namespace {

// The unit-area target mesh: a Shape's own mesh, a Mesh normalized, or a file read (with
// the default checks, as gfm-eval reads it) and normalized.
struct TargetInput {
  const Mesh* normalized = nullptr;                  // a Shape's
  const Eigen::VectorXi* input_to_vertex = nullptr;  // the Shape's file ids (a welded seam)
  const Mesh* mesh = nullptr;                        // to normalize
  std::string path;
};

TargetInput target_input(const py::handle& object) {
  TargetInput in;
  if (py::isinstance<Shape>(object)) {
    in.normalized = &object.cast<const Shape&>().mesh;
    in.input_to_vertex = &object.cast<const Shape&>().input_to_vertex;
  } else if (py::isinstance<Mesh>(object))
    in.mesh = &object.cast<const Mesh&>();
  else if (py::isinstance<py::str>(object) || py::hasattr(object, "__fspath__"))
    in.path = object.cast<std::filesystem::path>().string();
  else
    throw py::type_error("target: expected a gfm.Shape, a gfm.Mesh or a path");
  return in;
}

}  // namespace

void bind_eval(py::module_& m) {
  py::class_<PairErrors>(m, "PairErrors", "What gfm.geodesic_error returns (arrays are read-only views).")
      .def_property_readonly(
          "errors", [](const PairErrors& e) -> const Eigen::VectorXd& { return e.errors; },
          "One error per ground-truth line: d(T12[source_vts[l]], target_vts[l]) on the unit-area target.")
      .def_readonly("mean", &PairErrors::mean, "Mean of errors (x100 for the papers' tables).")
      .def_property_readonly(
          "errors_sym", [](const PairErrors& e) -> const Eigen::VectorXd& { return e.errors_sym; },
          "With source_sym_vts: per line, the smaller of the error and that against the mirrored ground truth.")
      .def_readonly("mean_sym", &PairErrors::mean_sym, "Mean of errors_sym (0 without source_sym_vts).")
      .def_property_readonly("has_sym", &PairErrors::has_sym)
      .def("__repr__",
           [](const PairErrors& e) { return "gfm.PairErrors(mean x100 = " + std::to_string(100 * e.mean) + ")"; });

  m.def(
      "geodesic_error",
      [](const py::handle& T12, const py::handle& target, const py::handle& source_vts, const py::handle& target_vts,
         const py::handle& source_sym_vts, const std::string& geodesic, const std::optional<std::string>& cache_dir,
         bool cache, double local_radius, int threads) {
        const Eigen::VectorXi T = index_vector(T12, 0, "geodesic_error: T12");
        const Eigen::VectorXi vts1 = index_vector(source_vts, static_cast<int>(T.size()), "geodesic_error: source_vts");
        const Eigen::VectorXi vts2 = index_vector(target_vts, 0, "geodesic_error: target_vts");
        const Eigen::VectorXi sym1 = source_sym_vts.is_none() ? Eigen::VectorXi()
                                                              : index_vector(source_sym_vts, static_cast<int>(T.size()),
                                                                             "geodesic_error: source_sym_vts");
        if (vts1.size() != vts2.size() || (sym1.size() > 0 && sym1.size() != vts1.size()))
          throw InputError("geodesic_error: source_vts, target_vts (and source_sym_vts) need the same length (" +
                           std::to_string(vts1.size()) + " and " + std::to_string(vts2.size()) + ")");
        if (!(local_radius >= 0)) throw InputError("geodesic_error: local_radius must be at least 0");
        GeodesicOracleOptions o;
        o.method = enum_parse<GeodesicMethod>(geodesic);
        o.cache_dir = !cache ? std::string() : cache_dir ? *cache_dir : default_cache_dir();
        o.threads = threads;
        o.local_radius = local_radius;
        const TargetInput in = target_input(target);
        py::gil_scoped_release release;
        const ThreadCount use(threads);
        Mesh own;
        MeshReport report;  // T12 and target_vts hold the file's ids; the geodesics are the welded mesh's
        if (!in.path.empty()) own = normalize_unit_area(read_mesh(in.path, MeshCheckPolicy(), &report));
        if (in.mesh) {
          check_mesh(*in.mesh, MeshCheckPolicy(), "target");
          own = normalize_unit_area(*in.mesh);
        }
        const Mesh& mesh = in.normalized ? *in.normalized : own;
        const Eigen::VectorXi& weld = in.input_to_vertex ? *in.input_to_vertex : report.input_to_vertex;
        const Eigen::VectorXi T_mesh = to_mesh_ids(T, weld, "geodesic_error: T12");
        const Eigen::VectorXi vts2_mesh = to_mesh_ids(vts2, weld, "geodesic_error: target_vts");
        if (vts2_mesh.size() > 0 && vts2_mesh.maxCoeff() >= mesh.num_vertices())
          throw InputError("geodesic_error: target_vts: index " + std::to_string(vts2_mesh.maxCoeff()) +
                           " is out of range (the target has " + std::to_string(mesh.num_vertices()) + " vertices)");
        std::unique_ptr<GeodesicOracle> oracle;
        try {
          oracle = std::make_unique<GeodesicOracle>(mesh, o);
        } catch (const InputError& e) {
          throw InputError((in.path.empty() ? std::string("target") : in.path) + ": " + e.what());
        }
        return evaluate_map(T_mesh, vts1, vts2_mesh, *oracle, sym1);
      },
      py::arg("T12"), py::arg("target"), py::arg("source_vts"), py::arg("target_vts"), py::kw_only(),
      py::arg("source_sym_vts") = py::none(), py::arg("geodesic") = enum_name(GeodesicMethod::Exact),
      py::arg("cache_dir") = py::none(), py::arg("cache") = true, py::arg("local_radius") = 0.25,
      py::arg("threads") = 0,
      "Geodesic errors of the point map T12 (source vertex -> target vertex) against ground truth (line l of "
      "source_vts and target_vts correspond, 0-based), as gfm-eval pair measures them: on the target scaled to "
      "unit area (a gfm.Shape, a gfm.Mesh or a path). geodesic: 'exact' or 'heat'; exact geodesics are cached "
      "in cache_dir (None: gfm.default_cache_dir(); cache=False: memory only). Returns a gfm.PairErrors.");
}

}  // namespace gfm::python
