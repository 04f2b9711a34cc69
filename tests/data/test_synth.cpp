#include "gfm/data/synth.h"

#include <gtest/gtest.h>

#include "gfm/data/correspondence.h"
#include "gfm/data/dataset.h"
#include "gfm/util/error.h"
#include "test_util.h"

using namespace gfm;

namespace {
SynthOptions small_options() {
  SynthOptions o;
  o.num_shapes = 3;
  o.num_test = 1;
  o.base_levels = 3;
  o.edge_length = 0.07;
  o.num_samples = 200;
  return o;
}
}  // namespace

TEST(Synth, FamilyHasIndependentConnectivityAndConsistentGroundTruth) {
  const SynthOptions o = small_options();
  const auto shapes = make_synth_family(o);
  ASSERT_EQ(shapes.size(), 3u);
  for (const auto& s : shapes) {
    EXPECT_NO_THROW(check_mesh(s.mesh, {}, s.name));  // clean, single component, manifold
    ASSERT_EQ(s.vts.size(), 200u);
    for (int v : s.vts) ASSERT_TRUE(v >= 0 && v < s.mesh.num_vertices());
  }
  EXPECT_FALSE(shapes[0].mesh.num_vertices() == shapes[1].mesh.num_vertices() && shapes[0].mesh.F == shapes[1].mesh.F);
  // Near-isometric deformations: short distances between ground-truth points are preserved
  // up to the re-meshing (nearest vertex, about one edge) and the small stretch of the bend.
  for (size_t s = 1; s < shapes.size(); ++s) {
    int checked = 0;
    for (int a = 0; a < 200; ++a)
      for (int b = a + 1; b < 200; ++b) {
        const double d0 = (shapes[0].mesh.V.row(shapes[0].vts[a]) - shapes[0].mesh.V.row(shapes[0].vts[b])).norm();
        if (d0 > 0.15) continue;
        const double d1 = (shapes[s].mesh.V.row(shapes[s].vts[a]) - shapes[s].mesh.V.row(shapes[s].vts[b])).norm();
        EXPECT_LT(std::abs(d1 - d0), 2.5 * o.edge_length + 0.15 * d0);
        ++checked;
      }
    EXPECT_GT(checked, 50);
  }
  // Deterministic for a seed.
  const auto again = make_synth_family(o);
  EXPECT_EQ(again[1].mesh.V, shapes[1].mesh.V);
  EXPECT_EQ(again[1].vts, shapes[1].vts);
}

TEST(Synth, WritesAFaustLikeDataset) {
  test::TempDir dir;
  const SynthOptions o = small_options();
  write_synth_dataset(dir.path.string(), make_synth_family(o), o.num_test);
  const Dataset d = open_dataset(dir.path.string());
  EXPECT_EQ(d.shapes.size(), 3u);
  EXPECT_EQ(d.train.size(), 2u);
  EXPECT_EQ(d.test.size(), 1u);
  const Mesh m = read_mesh(d.mesh_path(d.test[0]));
  EXPECT_EQ(read_vts(d.vts_path(d.test[0]), m.num_vertices()).size(), 200);
}

TEST(Synth, UprightPosesTurnAboutTheUpAxisOnly) {
  // Same draws, upright poses: a rotation about y leaves heights (y) alone, so the
  // undeformed shape 0 keeps the base shape's height range, up to the re-meshing. With
  // "any" poses, the random axes tilt the elongated shapes and their height ranges change.
  SynthOptions o = small_options();
  o.pose = "upright";
  const auto up = make_synth_family(o);
  o.pose = "any";
  const auto any = make_synth_family(o);
  auto height_spread = [](const SynthShape& s) { return s.mesh.V.col(1).maxCoeff() - s.mesh.V.col(1).minCoeff(); };
  // Shape 0 is undeformed: its heights are the base shape's in both poses only if upright.
  const Mesh base = synth_base_shape(o.base_levels);
  const double base_h = base.V.col(1).maxCoeff() - base.V.col(1).minCoeff();
  EXPECT_NEAR(height_spread(up[0]), base_h, 0.02 * base_h);
  bool any_differs = false;
  for (const auto& s : any) any_differs = any_differs || std::abs(height_spread(s) - base_h) > 0.1 * base_h;
  EXPECT_TRUE(any_differs);
  o.pose = "sideways";
  EXPECT_THROW(make_synth_family(o), InputError);
}
