// gfm._gfm: the compiled part of the Python package gfm (python/gfm/__init__.py re-exports
// it). The errors, the helpers every part uses, and the module's definition.
#include <cstdint>
#include <exception>
#include <limits>
#include <system_error>

#include "bindings.h"
#include "gfm/util/error.h"
#include "gfm/util/names.h"

namespace gfm::python {

void bind_errors(py::module_& m) {
  // Subclasses of the built-in exceptions: `except ValueError` catches a bad input, and
  // `except gfm.InputError` only the toolkit's. The message is the library's own.
  py::register_exception<InputError>(m, "InputError", PyExc_ValueError);
  py::register_exception<NumericalError>(m, "NumericalError", PyExc_ArithmeticError);
  py::register_exception<InternalError>(m, "InternalError", PyExc_RuntimeError);
  // A write that the machine failed (a full disk, an I/O error; util/fileio.h): OSError with
  // its errno, as Python's own file functions raise it.
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const std::system_error& e) {
      PyErr_SetObject(PyExc_OSError, py::make_tuple(e.code().value(), e.what()).ptr());
    }
  });
}

namespace {

// The array as int64 (any integer dtype, C order), after checking its dtype and shape.
py::array_t<std::int64_t, py::array::c_style> int64_array(const py::handle& object, int ndim, int cols,
                                                          const std::string& what) {
  const py::array a = py::array::ensure(object);
  if (!a) throw InputError(what + ": expected an array of integers");
  const char kind = a.dtype().kind();
  if (a.size() > 0 && kind != 'i' && kind != 'u')
    throw InputError(what + ": expected integers, got an array of dtype " + std::string(py::str(a.dtype())));
  const bool shape_ok = a.ndim() == ndim && (ndim == 1 || a.shape(1) == cols || (a.size() == 0 && a.shape(0) == 0));
  if (!shape_ok) {
    std::string shape;
    for (py::ssize_t d = 0; d < a.ndim(); ++d) shape += (d ? ", " : "") + std::to_string(a.shape(d));
    throw InputError(what + ": expected " + (ndim == 1 ? "a 1-D array" : "an n by " + std::to_string(cols) + " array") +
                     ", got shape (" + shape + ")");
  }
  return py::array_t<std::int64_t, py::array::c_style>::ensure(a);
}

int checked_index(std::int64_t v, int bound, const std::string& what) {
  if (v < 0 || v > std::numeric_limits<int>::max() || (bound > 0 && v >= bound))
    throw InputError(what + ": index " + std::to_string(v) + " is out of range" +
                     (bound > 0 ? " (0 to " + std::to_string(bound - 1) + ")" : std::string()));
  return static_cast<int>(v);
}

}  // namespace

Eigen::MatrixXi index_matrix(const py::handle& array, int cols, int bound, const std::string& what) {
  const auto a = int64_array(array, 2, cols, what);
  const auto r = a.unchecked<2>();
  Eigen::MatrixXi out(a.shape(0), cols);
  for (py::ssize_t i = 0; i < a.shape(0); ++i)
    for (int j = 0; j < cols; ++j) out(i, j) = checked_index(r(i, j), bound, what);
  return out;
}

Eigen::VectorXi index_vector(const py::handle& array, int bound, const std::string& what) {
  const auto a = int64_array(array, 1, 0, what);
  const auto r = a.unchecked<1>();
  Eigen::VectorXi out(a.shape(0));
  for (py::ssize_t i = 0; i < a.shape(0); ++i) out(i) = checked_index(r(i), bound, what);
  return out;
}

MeshCheckPolicy mesh_policy(bool triangulate, bool allow_components, bool allow_non_manifold, bool allow_degenerate,
                            bool allow_unreferenced) {
  MeshCheckPolicy p;
  p.triangulate = triangulate;
  p.allow_components = allow_components;
  p.allow_non_manifold = allow_non_manifold;
  p.allow_degenerate = allow_degenerate;
  p.allow_unreferenced = allow_unreferenced;
  return p;
}

ShapeOptions shape_options(int k, const std::string& mass, const std::optional<std::string>& cache_dir, bool cache,
                           const MeshCheckPolicy& policy) {
  ShapeOptions o;
  o.k = k;
  o.mass = enum_parse<MassType>(mass);
  o.cache_dir = !cache ? std::string() : cache_dir ? *cache_dir : default_cache_dir();
  o.policy = policy;
  return o;
}

ShapeInput shape_input(const py::handle& object, const std::string& role) {
  ShapeInput in;
  in.role = role;
  if (py::isinstance<Shape>(object))
    in.shape = &object.cast<const Shape&>();
  else if (py::isinstance<Mesh>(object))
    in.mesh = &object.cast<const Mesh&>();
  else if (py::isinstance<py::str>(object) || py::hasattr(object, "__fspath__"))
    in.path = object.cast<std::filesystem::path>().string();
  else
    throw py::type_error(role + ": expected a gfm.Shape, a gfm.Mesh or a path, got " +
                         std::string(py::str(py::type::of(object))));
  return in;
}

const Shape& resolve_shape(const ShapeInput& in, const ShapeOptions& options, const std::string& up,
                           std::optional<Shape>& storage) {
  const Eigen::Matrix3d R = rotation_to_y_up(up);  // a bad axis is refused before any work
  const bool turn = !R.isIdentity();
  if (in.shape && !turn) return *in.shape;
  if (in.shape) {
    storage.emplace(*in.shape);
  } else if (in.mesh) {
    check_mesh(*in.mesh, options.policy, in.role);
    storage.emplace(make_shape(*in.mesh, options, in.role));
  } else {
    storage.emplace(load_shape(in.path, options));
  }
  if (turn) turn_up(*storage, up);
  return *storage;
}

}  // namespace gfm::python

PYBIND11_MODULE(_gfm, m) {
  using namespace gfm::python;
  m.doc() = "Dense correspondences between non-rigid 3D triangle meshes (gfm, docs/python.md)";
  m.attr("__version__") = GFM_VERSION;
  bind_errors(m);
  bind_mesh(m);
  bind_shape(m);
  bind_match(m);
  bind_eval(m);
  m.def(
      "set_num_threads", [](int threads) { omp_set_num_threads(threads < 1 ? omp_get_num_procs() : threads); },
      py::arg("threads"),
      "Worker threads (OpenMP) of the calls made from this Python thread; 0: all cores. Each long call also "
      "takes threads=N for itself.");
  m.def("get_num_threads", &omp_get_max_threads, "Worker threads (OpenMP) of the calls made from this Python thread.");
  m.def("default_cache_dir", &gfm::default_cache_dir,
        "The cache folder of the bases (and geodesics) when cache_dir is None: $GFM_CACHE_DIR, else "
        "$XDG_CACHE_HOME/gfm, else ~/.cache/gfm.");
}
