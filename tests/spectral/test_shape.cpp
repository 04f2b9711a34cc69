#include "gfm/spectral/shape.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "gfm/spectral/descriptors.h"
#include "gfm/util/error.h"
#include "test_util.h"

using namespace gfm;
using gfm::test::TempDir;

TEST(Shape, NormalizesAndDecomposes) {
  Mesh m = test::bumpy_sphere(2);
  m.V *= 3.0;
  const Shape s = make_shape(m, test::with_k(20));
  EXPECT_NEAR(s.mass.sum(), 1.0, 1e-12);
  EXPECT_NEAR(s.original_area * s.scale * s.scale, 1.0, 1e-12);
  EXPECT_EQ(s.basis.size(), 20);
  EXPECT_LT(orthonormality_error(s.basis, s.mass), 1e-9);
  // On a unit-area shape, Weyl's law puts lambda_k near 4 pi k.
  EXPECT_GT(s.basis.evals(19), 4 * M_PI * 19 * 0.5);
  EXPECT_LT(s.basis.evals(19), 4 * M_PI * 19 * 2.0);
}

TEST(Shape, CacheRoundTripAndKeys) {
  TempDir dir;
  const Mesh m = test::bumpy_sphere(2);
  ShapeOptions o;
  o.k = 15;
  o.cache_dir = dir.file("cache");
  const Shape a = make_shape(m, o);
  EXPECT_FALSE(a.basis_from_cache);
  const Shape b = make_shape(m, o);
  EXPECT_TRUE(b.basis_from_cache);
  EXPECT_EQ(a.basis.evals, b.basis.evals);
  EXPECT_EQ(a.basis.evecs, b.basis.evecs);
  // Every parameter that changes the result changes the key.
  ShapeOptions o2 = o;
  o2.k = 16;
  EXPECT_FALSE(make_shape(m, o2).basis_from_cache);
  ShapeOptions o3 = o;
  o3.mass = MassType::MixedVoronoi;
  EXPECT_FALSE(make_shape(m, o3).basis_from_cache);
  Mesh moved = m;
  moved.V(0, 0) += 1e-3;
  EXPECT_FALSE(make_shape(moved, o).basis_from_cache);
  // The key is taken on the normalized mesh, so it sees the perturbation too.
  EXPECT_NE(basis_cache_key(normalize_unit_area(m), o), basis_cache_key(normalize_unit_area(moved), o));
}

TEST(Shape, CorruptCacheFileIsRecomputed) {
  TempDir dir;
  const Mesh m = test::bumpy_sphere(2);
  ShapeOptions o;
  o.k = 10;
  o.cache_dir = dir.file("cache");
  const Shape a = make_shape(m, o);
  for (const auto& e : std::filesystem::directory_iterator(o.cache_dir)) {
    // Truncate every cache file to half its length.
    const auto size = std::filesystem::file_size(e.path());
    std::filesystem::resize_file(e.path(), size / 2);
  }
  const Shape b = make_shape(m, o);
  EXPECT_FALSE(b.basis_from_cache);
  EXPECT_LT((a.basis.evals - b.basis.evals).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_TRUE(make_shape(m, o).basis_from_cache);  // rewritten
}

TEST(Shape, TooManyEigenpairsIsAnInputError) { EXPECT_THROW(make_shape(icosphere(0), test::with_k(20)), InputError); }

TEST(Shape, LoadShapeFromFile) {
  TempDir dir;
  const std::string p = dir.file("blob.ply");
  write_mesh(p, test::bumpy_sphere(2));
  const Shape s = load_shape(p, test::with_k(10));
  EXPECT_EQ(s.name, "blob");
  EXPECT_EQ(s.path, p);
}

TEST(Descriptors, HksAndWksConstantOnSphere) {
  // With whole eigenspaces of the sphere, sum_j phi_j(x)^2 over an eigenspace is constant
  // (addition theorem), so both signatures are constant up to discretization.
  const Mesh m = icosphere(4);
  const Shape s = make_shape(m, test::with_k(16));  // 1 + 3 + 5 + 7
  for (const Eigen::MatrixXd& F : {heat_kernel_signature(s.basis, 8), wave_kernel_signature(s.basis, 8)}) {
    for (int c = 0; c < F.cols(); ++c) {
      const double mean = F.col(c).mean();
      const double dev = (F.col(c).array() - mean).abs().maxCoeff();
      EXPECT_GT(mean, 0);
      EXPECT_LT(dev / mean, 0.03) << "column " << c;
    }
  }
}

TEST(Descriptors, InvariantUnderRigidMotionAndScale) {
  const Mesh m = test::bumpy_sphere(3);
  Mesh moved = m;
  Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  moved.V = (m.V * R.transpose() * 2.5).rowwise() + Eigen::RowVector3d(4, -1, 2);
  const Shape a = make_shape(m, test::with_k(30)), b = make_shape(moved, test::with_k(30));
  const Eigen::MatrixXd wa = wave_kernel_signature(a.basis, 20), wb = wave_kernel_signature(b.basis, 20);
  const Eigen::MatrixXd ha = heat_kernel_signature(a.basis, 20), hb = heat_kernel_signature(b.basis, 20);
  EXPECT_LT((wa - wb).cwiseAbs().maxCoeff() / wa.cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LT((ha - hb).cwiseAbs().maxCoeff() / ha.cwiseAbs().maxCoeff(), 1e-6);
}

TEST(Descriptors, NormalizedColumnsHaveUnitMassNorm) {
  const Shape s = make_shape(test::bumpy_sphere(2), test::with_k(20));
  Eigen::MatrixXd F = wave_kernel_signature(s.basis, 10);
  normalize_descriptor_columns(F, s.mass);
  for (int c = 0; c < F.cols(); ++c) EXPECT_NEAR(F.col(c).cwiseProduct(s.mass).dot(F.col(c)), 1.0, 1e-12);
  EXPECT_GT(F.minCoeff(), 0.0);
}

TEST(Shape, UpAxisRotationsTakeTheAxisToY) {
  const std::vector<std::pair<std::string, Eigen::Vector3d>> axes = {
      {"x", Eigen::Vector3d::UnitX()},   {"y", Eigen::Vector3d::UnitY()},   {"z", Eigen::Vector3d::UnitZ()},
      {"-x", -Eigen::Vector3d::UnitX()}, {"-y", -Eigen::Vector3d::UnitY()}, {"-z", -Eigen::Vector3d::UnitZ()}};
  for (const auto& [name, dir] : axes) {
    const Eigen::Matrix3d R = rotation_to_y_up(name);
    EXPECT_EQ(R * dir, Eigen::Vector3d::UnitY()) << name;
    EXPECT_EQ(R * R.transpose(), Eigen::Matrix3d::Identity()) << name;
    EXPECT_EQ(R.determinant(), 1.0) << name;  // a rotation, not a mirror
  }
  EXPECT_THROW(rotation_to_y_up("up"), InputError);
  EXPECT_THROW(rotation_to_y_up("+y"), InputError);

  // A shape turned up keeps its basis and mass and has its vertices rotated.
  Shape s = make_shape(test::bumpy_sphere(2), test::with_k(8));
  const Shape before = s;
  turn_up(s, "z");
  EXPECT_EQ(s.mesh.V, before.mesh.V * rotation_to_y_up("z").transpose());
  EXPECT_EQ(s.mesh.V.col(1), before.mesh.V.col(2));
  EXPECT_EQ(s.basis.evecs, before.basis.evecs);
  EXPECT_EQ(s.mass, before.mass);
}
