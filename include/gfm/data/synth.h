// Synthetic near-isometric shape families with ground truth, for tests and the quickstart:
// one asymmetric base shape, deformed by smooth bends and twists (close to isometries), each
// deformed copy re-meshed independently (CGAL isotropic remeshing) so that, as in FAUST_r,
// no two shapes share connectivity. The ground truth is written the FAUST_r way: a set of
// sample points on the base shape, and for every shape a .vts file whose line l is the
// (1-based) vertex nearest to sample l after deformation.
#pragma once

#include <string>
#include <vector>

#include "gfm/mesh/mesh.h"

namespace gfm {

struct SynthOptions {
  int num_shapes = 12;         // shapes in the family
  int num_test = 4;            // the last num_test shapes form the test split
  int base_levels = 5;         // icosphere subdivision of the base shape (10 * 4^levels + 2 vertices)
  double edge_length = 0.035;  // target edge length of the re-meshing, on the unit-area shape
  int num_samples = 1000;      // ground-truth sample points (vts lines)
  double bend = 0.6;           // largest bend angle (radians over the shape's length)
  double twist = 0.5;          // largest twist angle
  // Each shape's rigid pose: "any" (a random rotation about a random axis: intrinsic
  // methods must not care) or "upright" (a random rotation about the up axis y only: the
  // shapes share an up direction, as scanned people and animals do, which is what a learned
  // model trained with rotations about y expects). Both draw the same random numbers, so
  // the two families differ only in their poses (and so in their re-meshings).
  std::string pose = "any";
  unsigned seed = 1;
};

struct SynthShape {
  std::string name;
  Mesh mesh;
  std::vector<int> vts;  // 0-based; entry l corresponds to sample l on every shape
};

// The asymmetric, elongated base shape (before any deformation), unit area.
Mesh synth_base_shape(int levels);

// Makes the family (deterministic for a given seed).
std::vector<SynthShape> make_synth_family(const SynthOptions& options);

// Writes the family in the FAUST_r layout under root: off/NAME.off, corres/NAME.vts (1-based),
// splits/train.txt and splits/test.txt.
void write_synth_dataset(const std::string& root, const std::vector<SynthShape>& shapes, int num_test);

}  // namespace gfm
