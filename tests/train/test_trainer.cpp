// What training feeds the model, seen through TrainHooks::batch: with re-meshed copies, each
// slot of a batch is a training shape or one of its copies; every pair's C_gt is the fit of
// the two shapes actually used (their ground truths in their own bases); the network gets
// those shapes' preparations; and a copy's ground truth lands next to the original's.
#include "gfm/train/trainer.h"

#include <gtest/gtest.h>

#include <map>
#include <string>

#include "gfm/data/correspondence.h"
#include "gfm/data/dataset.h"
#include "gfm/fmaps/pointmap.h"
#include "gfm/mesh/remesh.h"
#include "gfm/spectral/shape.h"
#include "synth_data.h"
#include "test_util.h"

using namespace gfm;

TEST(Trainer, RemeshedCopiesAreTrainedWithTheirOwnGroundTruth) {
  test::TempDir dir;
  const std::string data = test::write_small_dataset(dir.file("data"), 5, 1);  // 4 training shapes
  TrainConfig cfg;
  cfg.dataset = data;
  cfg.output = dir.file("run");
  cfg.cache_dir = dir.file("cache");
  cfg.val_pairs = 0;
  cfg.epochs = 2;
  cfg.batch_pairs = 2;
  cfg.remesh_copies = 2;
  cfg.threads = 2;
  cfg.model.network.widths = {8, 16, 32};
  cfg.model.network.out_features = 16;
  cfg.model.k = 8;
  cfg.model.network.dl = 0.08;
  const int k = cfg.model.k;

  std::map<std::string, Shape> originals;  // by name, as loaded on their own
  const Dataset ds = open_dataset(data);
  ShapeOptions so;
  so.k = cfg.k_store;
  for (const std::string& name : ds.train) originals[name] = load_shape(ds.mesh_path(name), so);

  TrainHooks hooks;
  int slots = 0, copies = 0, steps = 0;
  std::map<std::string, int> copy_vertices;  // a copy is the same mesh at every step
  hooks.batch = [&](const TrainBatch& b) {
    ++steps;
    ASSERT_EQ(b.shapes.size(), b.prepared.size());
    ASSERT_EQ(b.shapes.size(), b.vts.size());
    for (size_t q = 0; q < b.shapes.size(); ++q) {
      const Shape& s = *b.shapes[q];
      ++slots;
      // The network gets this shape's preparation: its name and its eigenvalues.
      EXPECT_EQ(b.prepared[q]->name, s.name);
      ASSERT_EQ(b.prepared[q]->evals.size(), k);
      EXPECT_EQ(b.prepared[q]->evals, s.basis.evals.head(k));
      const size_t tilde = s.name.find('~');
      if (tilde == std::string::npos) {
        ASSERT_TRUE(originals.count(s.name)) << s.name;
        EXPECT_EQ(s.basis.evecs.cols(), cfg.k_store);
        continue;
      }
      ++copies;
      const std::string of = s.name.substr(0, tilde), c = s.name.substr(tilde + 1);
      ASSERT_TRUE(originals.count(of)) << s.name;
      EXPECT_TRUE(c == "1" || c == "2") << s.name;
      EXPECT_EQ(s.basis.evecs.cols(), k);  // a copy keeps the eigenpairs training reads
      const Shape& o = originals.at(of);
      EXPECT_NE(s.num_vertices(), o.num_vertices()) << s.name;
      if (copy_vertices.count(s.name)) {
        EXPECT_EQ(copy_vertices[s.name], s.num_vertices());
      }
      copy_vertices[s.name] = s.num_vertices();
      // Its ground truth: line l is the copy's vertex nearest the original's vertex on line l,
      // so within an edge of it (both shapes are unit-area and centred, the copy again after
      // its re-meshing, which moves it by far less than an edge).
      const double edge = mean_edge_length(s.mesh);
      const Eigen::VectorXi& v = *b.vts[q];
      const Eigen::VectorXi truth = read_vts(ds.vts_path(of), o.num_vertices());
      ASSERT_EQ(v.size(), truth.size());
      for (Eigen::Index l = 0; l < v.size(); ++l)
        ASSERT_LT((s.mesh.V.row(v(l)) - o.mesh.V.row(truth(l))).norm(), 1.5 * edge) << s.name << " line " << l;
    }
    // Every pair's C_gt is the fit of the two shapes of the slots it names.
    ASSERT_EQ(b.pairs.size(), b.C_gt.size());
    for (size_t p = 0; p < b.pairs.size(); ++p) {
      const auto [a, t] = b.pairs[p];
      const Eigen::MatrixXd expect = fmap_from_correspondences(
          *b.vts[static_cast<size_t>(a)], *b.vts[static_cast<size_t>(t)], b.shapes[static_cast<size_t>(a)]->basis.evecs,
          b.shapes[static_cast<size_t>(t)]->basis.evecs, k, k);
      EXPECT_LT((*b.C_gt[p] - expect).norm(), 1e-12 * expect.norm()) << "step " << b.step << " pair " << p;
    }
  };
  const TrainResult r = train(cfg, RunStart::fresh, hooks);
  EXPECT_TRUE(r.finished);
  EXPECT_EQ(steps, 12);  // 12 ordered pairs in batches of 2, two epochs
  // Each slot is the shape or one of its two copies with equal chances: about 2 in 3 copies.
  std::printf("%d of %d slots were re-meshed copies, %zu distinct copies\n", copies, slots, copy_vertices.size());
  EXPECT_GT(copies, slots / 3);
  EXPECT_LT(copies, slots - slots / 8);
  EXPECT_GE(copy_vertices.size(), 5u);  // of the 8
}
