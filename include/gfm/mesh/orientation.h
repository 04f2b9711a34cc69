// Consistent, outward face orientation. The orientation-preserving term of the functional-map
// solve (fmaps/orientation.h) reads left from right off the winding of the faces, so a face
// listed clockwise, or a whole mesh whose faces wind inwards, would turn the term against
// the map it should favour.
#pragma once

#include <Eigen/Core>
#include <string>

#include "gfm/mesh/mesh.h"

namespace gfm {

struct FaceOrientation {
  // +1 or -1 per face: reversing the faces marked -1 (swapping two corners) makes every
  // pair of faces that share an edge traverse it in opposite directions, and makes each
  // connected piece of the surface enclose a positive signed volume (outward winding).
  Eigen::VectorXi sign;
  int faces_reversed = 0;   // faces marked -1
  int pieces = 0;           // pieces of faces connected through edges shared by exactly two faces
  int pieces_inverted = 0;  // pieces whose whole winding was reversed (outwards, or to the file's majority)
  int pieces_open = 0;      // pieces with a long boundary: oriented by the file's winding, not by a volume
  int pieces_flat = 0;      // closed pieces whose volume is near zero (under 1e-3 area^1.5): a guess
};

// Orients the faces of a mesh. Faces are joined across edges that exactly two faces share
// (an edge of more faces joins none); in each piece the face of lowest index keeps its
// winding and the others follow it. A closed piece is then reversed as a whole if its signed
// volume (taken about the mean of its faces' corners) is negative, and so is a piece with a
// few holes. An open piece (a boundary longer than 0.25 sqrt(area): a partial scan, a patch)
// has no inside: it is reversed only if most of its faces were listed the other way, so that
// the file's winding decides. Throws InputError,
// with `name` and the two faces, for a surface that cannot be oriented (a Moebius strip).
FaceOrientation orient_faces(const Mesh& mesh, const std::string& name = "mesh");

}  // namespace gfm
