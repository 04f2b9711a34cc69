// The shapes training reads (private to src/train/): the training and validation shapes with
// their ground truths, the re-meshed copies of the training shapes, and the ground-truth
// functional map of a pair.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "gfm/data/dataset.h"
#include "gfm/nn/geomfmaps.h"
#include "gfm/spectral/shape.h"
#include "gfm/train/trainer.h"

namespace gfm::training {

// The network's types (GeomFmaps, PreparedShape, ModelFile, ...) by their own names.
using namespace ::gfm::nn;

using Log = std::function<void(const std::string&)>;

struct DataShape {
  Shape shape;
  Eigen::VectorXi vts;     // ground truth: vertex vts(i) of this shape is point i of the template
  PreparedShape prepared;  // what the network reads (subsampling, pyramid, basis)
};

// The options shapes are loaded with: k_store eigenpairs, the mass, the cache.
ShapeOptions shape_options(const TrainConfig& cfg);

// Whether load_split reads the shapes' ground truths.
enum class GroundTruthNeed {
  Required,   // every shape's (an error for a shape without one)
  IfPresent,  // the shapes' that have one (the others' vts stay empty)
  None,       // none (every vts stays empty)
};

// The shapes `names` of the dataset with their ground truths (corres/NAME.vts, or the identity),
// as `need` says. every_rank: every rank calls this for the same names (the training shapes), so that the
// bases can be shared out; otherwise one rank alone does (the validation shapes, on rank 0).
// Throws InputError for a shape without ground truth when it is required.
std::vector<DataShape> load_split(const Dataset& ds, const std::vector<std::string>& names, const TrainConfig& cfg,
                                  const Log& log, bool every_rank, GroundTruthNeed need);

// Throws InputError unless every shape's ground truth has the length of the first's.
void check_ground_truth_lengths(const std::vector<DataShape>& shapes);

// The re-meshed copies of the training shapes (cfg.remesh_copies of each): entry s * N + c is
// copy c of shape s, named NAME~(c + 1). Its edge length is drawn from the stream (seed,
// kRemeshEdge, FNV-1a of that name), so a copy depends on the seed, the shape and c only, not
// on N or on the shape's place in the split, and the cache serves it to any run that asks for
// it again. A copy's basis has model.eigs_needed() eigenpairs, all that training reads of it
// (ground truth, spectral projection and DiffusionNet's inputs), not k_store. Over MPI ranks with a cache, entry i is
// made first on rank i % R alone (re-meshing and basis, into the shared cache) and read by the other ranks; the entries
// are shared out over the threads.
std::vector<DataShape> remeshed_copies(const std::vector<DataShape>& originals, const TrainConfig& cfg, const Log& log);

// C_gt of the pair (a, b), k by k: the least-squares functional map of their ground truths
// (fmap_from_correspondences). Throws InputError when the ground truths differ in length.
Eigen::MatrixXd fit_ground_truth(const DataShape& a, const DataShape& b, int k);

}  // namespace gfm::training
