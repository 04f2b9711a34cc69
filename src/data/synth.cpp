#include "gfm/data/synth.h"

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <random>
#include <sstream>

#include "gfm/data/correspondence.h"
#include "gfm/mesh/primitives.h"
#include "gfm/mesh/remesh.h"
#include "gfm/spatial/nearest_neighbors.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"

namespace gfm {

namespace {

// A smooth, nearly isometric deformation of the elongated base: bend about the z axis and
// twist about the x axis, both growing along x.
Eigen::MatrixXd deform(const Eigen::MatrixXd& V, double bend, double twist) {
  const double xmin = V.col(0).minCoeff(), xmax = V.col(0).maxCoeff();
  const double len = xmax - xmin;
  Eigen::MatrixXd out(V.rows(), 3);
  for (int i = 0; i < V.rows(); ++i) {
    const double s = (V(i, 0) - xmin) / len;  // 0..1 along the shape
    // Twist: rotate the cross-section (y, z) by twist * s.
    const double ta = twist * (s - 0.5);
    const double y = std::cos(ta) * V(i, 1) - std::sin(ta) * V(i, 2);
    const double z = std::sin(ta) * V(i, 1) + std::cos(ta) * V(i, 2);
    // Bend: the axis follows an arc of total angle `bend`; a point at height y above the axis
    // keeps its distance to the arc (an isometry of the axis, stretching the cross-section slightly).
    if (std::abs(bend) < 1e-9) {
      out.row(i) << V(i, 0), y, z;
      continue;
    }
    const double radius = len / bend;
    const double angle = bend * (s - 0.5);
    const double r = radius - y;
    out.row(i) << r * std::sin(angle), radius - r * std::cos(angle), z;
  }
  return out;
}

}  // namespace

Mesh synth_base_shape(int levels) {
  Mesh m = icosphere(levels);
  for (int i = 0; i < m.num_vertices(); ++i) {
    const Eigen::Vector3d p = m.V.row(i);
    // Elongated along x, with bumps placed so that no reflection or rotation maps it to itself.
    double r = 1.0 + 0.45 * std::exp(-6.0 * (p - Eigen::Vector3d(0.5, 0.7, 0.3)).squaredNorm()) +
               0.35 * std::exp(-8.0 * (p - Eigen::Vector3d(-0.6, -0.2, 0.75)).squaredNorm()) -
               0.25 * std::exp(-5.0 * (p - Eigen::Vector3d(0.1, -0.8, -0.5)).squaredNorm());
    Eigen::Vector3d q = p * r;
    q.x() *= 2.6;
    q.y() *= 1.0 + 0.35 * q.x() / 2.6;  // thicker at one end
    m.V.row(i) = q.transpose();
  }
  return normalize_unit_area(m);
}

std::vector<SynthShape> make_synth_family(const SynthOptions& o) {
  if (o.num_shapes < 2 || o.num_test < 1 || o.num_test >= o.num_shapes)
    throw InputError("synth: need at least 2 shapes and 1 <= num_test < num_shapes");
  if (o.pose != "any" && o.pose != "upright") throw InputError("synth: pose must be \"any\" or \"upright\"");
  const bool upright = o.pose == "upright";
  const Mesh base = synth_base_shape(o.base_levels);
  std::mt19937 rng(o.seed);
  std::vector<int> ids(base.num_vertices());
  for (int i = 0; i < base.num_vertices(); ++i) ids[i] = i;
  std::shuffle(ids.begin(), ids.end(), rng);
  const int ns = std::min(o.num_samples, base.num_vertices());
  std::uniform_real_distribution<double> u(-1.0, 1.0), scale(0.92, 1.08);
  std::vector<SynthShape> out(o.num_shapes);
  for (int s = 0; s < o.num_shapes; ++s) {
    const double bend = s == 0 ? 0.0 : o.bend * u(rng), twist = s == 0 ? 0.0 : o.twist * u(rng);
    const double edge = o.edge_length * scale(rng);
    Mesh deformed = base;
    deformed.V = deform(base.V, bend, twist);
    // A random rigid motion: the pipeline must not depend on pose. The draws are sequenced
    // explicitly (the order of evaluation of function arguments is unspecified).
    const double az = u(rng), ay = u(rng), ax = u(rng), angle = 3.14159 * u(rng);
    const Eigen::Vector3d axis = upright ? Eigen::Vector3d::UnitY() : Eigen::Vector3d(ax, ay, az).normalized();
    const Eigen::Matrix3d R = Eigen::AngleAxisd(angle, axis).toRotationMatrix();
    deformed.V = deformed.V * R.transpose();
    SynthShape& sh = out[s];
    char name[32];
    std::snprintf(name, sizeof name, "synth_%03d", s);
    sh.name = name;
    sh.mesh = remesh_isotropic(deformed, edge, 4, "synth: " + sh.name);
    // Ground truth: the vertex of the re-meshed shape nearest to each deformed sample point.
    Eigen::MatrixXd samples(ns, 3);
    for (int l = 0; l < ns; ++l) samples.row(l) = deformed.V.row(ids[l]);
    const Eigen::VectorXi nn = nearest_neighbors(sh.mesh.V, samples);
    sh.vts.assign(nn.data(), nn.data() + nn.size());
  }
  return out;
}

void write_synth_dataset(const std::string& root, const std::vector<SynthShape>& shapes, int num_test) {
  namespace fs = std::filesystem;
  for (const char* sub : {"off", "corres", "splits"}) fs::create_directories(fs::path(root) / sub);
  std::ostringstream train, test;
  for (size_t s = 0; s < shapes.size(); ++s) {
    const SynthShape& sh = shapes[s];
    write_mesh((fs::path(root) / "off" / (sh.name + ".off")).string(), sh.mesh);
    std::ostringstream vts;
    for (int v : sh.vts) vts << v + 1 << "\n";
    atomic_write_string((fs::path(root) / "corres" / (sh.name + ".vts")).string(), vts.str());
    (s + num_test >= shapes.size() ? test : train) << sh.name << "\n";
  }
  atomic_write_string((fs::path(root) / "splits" / "train.txt").string(), train.str());
  atomic_write_string((fs::path(root) / "splits" / "test.txt").string(), test.str());
}

}  // namespace gfm
