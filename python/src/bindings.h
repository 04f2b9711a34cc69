// The Python module gfm._gfm (docs/python.md): what its parts share. Each part binds one
// area of the library; module.cpp puts them together.
//
// Conventions of the whole module:
//   - Arrays out are the library's Eigen matrices, moved into the object that returns them
//     and seen from numpy without a copy (read-only views that keep that object alive).
//     Eigen stores them column by column: numpy sees Fortran-ordered arrays.
//   - Arrays in are copied into what the library takes (Eigen's float64 matrices, int32
//     indices). The large ones never cross: functions take Shapes, whose bases and masses
//     stay where they are.
//   - Long calls release the GIL; other Python threads run meanwhile.
//   - The library's InputError is raised as gfm.InputError (a ValueError), NumericalError as
//     gfm.NumericalError (an ArithmeticError), both with the library's message.
#pragma once

#include <omp.h>
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <Eigen/Core>
#include <filesystem>
#include <mutex>
#include <optional>
#include <string>

#include "gfm/match/learned.h"
#include "gfm/mesh/mesh.h"
#include "gfm/spectral/shape.h"

namespace gfm::python {

namespace py = pybind11;

void bind_errors(py::module_& m);
void bind_mesh(py::module_& m);   // Mesh, reading and writing, primitives, the synthetic family
void bind_shape(py::module_& m);  // Shape: the normalized mesh, its mass, basis and descriptors
void bind_match(py::module_& m);  // match, zoomout, point maps and functional maps, LearnedModel
void bind_eval(py::module_& m);   // geodesic_error

// Sets OpenMP's thread count of the calling thread for one call (threads > 0), and puts the
// previous count back at the end; threads <= 0 leaves it as it is (all cores, or
// $OMP_NUM_THREADS).
class ThreadCount {
 public:
  explicit ThreadCount(int threads) : saved_(omp_get_max_threads()), set_(threads > 0) {
    if (set_) omp_set_num_threads(threads);
  }
  ~ThreadCount() {
    if (set_) omp_set_num_threads(saved_);
  }
  ThreadCount(const ThreadCount&) = delete;
  ThreadCount& operator=(const ThreadCount&) = delete;

 private:
  int saved_;
  bool set_;
};

// Indices from a numpy array of integers (any integer dtype) with `cols` columns, or a 1-D
// array when cols == 0; each in [0, bound) when bound > 0. `what` names the argument in
// the InputError thrown for another dtype, shape or range.
Eigen::MatrixXi index_matrix(const py::handle& array, int cols, int bound, const std::string& what);
Eigen::VectorXi index_vector(const py::handle& array, int bound, const std::string& what);

// The validation options of a mesh read or made (mesh.h), as the keyword arguments name them.
MeshCheckPolicy mesh_policy(bool triangulate, bool allow_components, bool allow_non_manifold,
                            bool allow_degenerate = false, bool allow_unreferenced = false);

// The options of a shape made by the module (the tools' --k-store, --mass, --cache-dir,
// --no-cache and the mesh checks). cache_dir: None for the tools' default folder.
ShapeOptions shape_options(int k, const std::string& mass, const std::optional<std::string>& cache_dir, bool cache,
                           const MeshCheckPolicy& policy);

// What a Python argument that stands for a shape holds: a Shape, a Mesh or a path. The
// pointers refer to objects the caller's arguments keep alive.
struct ShapeInput {
  const Shape* shape = nullptr;
  const Mesh* mesh = nullptr;
  std::string path;
  std::string role;  // "source", "target": the name of a shape made from a Mesh
};
ShapeInput shape_input(const py::handle& object, const std::string& role);

// The shape itself, or one made from the mesh or read from the file with `options`, turned
// so that `up` points along +y (a given shape is copied first when it has to be turned).
// Runs without the GIL: `storage` receives what had to be made.
const Shape& resolve_shape(const ShapeInput& in, const ShapeOptions& options, const std::string& up,
                           std::optional<Shape>& storage);

// A trained model, as Python holds it: the model, its file, and a lock, since the network
// keeps its activations between calls (one call at a time per model).
struct Model {
  explicit Model(LearnedModel m, std::string file) : model(std::move(m)), path(std::move(file)) {}
  LearnedModel model;
  std::string path;
  BatchNormStatistics statistics = BatchNormStatistics::Shape;
  std::mutex mutex;
};

}  // namespace gfm::python
