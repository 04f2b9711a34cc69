// A shape as the learned model reads it (docs/method.md), prepared once per shape: the points
// the backbone sees, the rows of the basis that carry its features to spectral coefficients,
// and what its backbone needs.
//
//   KPConv:       the normalized mesh's vertices grid-subsampled at dl (the level-0 points),
//                 Phi_sub and (M Phi)_sub carried along, and the point pyramid.
//   DiffusionNet: every vertex, Phi and M Phi themselves, the per-vertex input features
//                 (WKS, HKS or xyz) and the surface operators (diffusion basis, gradients).
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>

#include "gfm/fmaps/orientation.h"
#include "gfm/nn/diffusion_net.h"
#include "gfm/nn/model_config.h"
#include "gfm/nn/params.h"
#include "gfm/pointcloud/pyramid.h"
#include "gfm/pointcloud/subsample.h"
#include "gfm/spectral/shape.h"

namespace gfm::nn {

// What the DiffusionNet backbone reads of a shape, in the network's scalar type.
template <typename Scalar>
struct SurfaceInputs {
  SurfaceOperators<Scalar> operators;  // diffusion basis and vertex gradients
  Matrix<Scalar> features;             // per-vertex input features (V by in_channels)
  InputType input = InputType::Wks;    // what they are
};

struct PreparedShape {
  std::string name;
  SubsampledShape sub;              // the points (n by 3), Phi_sub and MPhi_sub (n by k)
  Pyramid pyramid;                  // KPConv: levels() levels, cropped to config.limits
  Eigen::VectorXd evals;            // the first k eigenvalues
  SpectralOrientation orientation;  // operators of the first k eigenfunctions (config.orient > 0)
  // DiffusionNet: in the precision prepare_shape was asked for (float unless said otherwise).
  std::shared_ptr<const SurfaceInputs<float>> surface32;
  std::shared_ptr<const SurfaceInputs<double>> surface64;
  int size() const { return static_cast<int>(sub.points.rows()); }
  // The DiffusionNet inputs in Scalar, or null when prepared without them (or in the other precision).
  template <typename Scalar>
  const SurfaceInputs<Scalar>* surface() const {
    if constexpr (std::is_same_v<Scalar, float>)
      return surface32.get();
    else
      return surface64.get();
  }
};

// The orientation operators of a shape's first k eigenfunctions, with its faces wound
// outwards (orient_faces; throws InputError for a surface that cannot be oriented).
SpectralOrientation shape_orientation(const Shape& shape, int k);

// From a shape (normalized mesh and its basis with at least config.eigs_needed() eigenpairs).
// Scalar: the precision of the network that reads it (DiffusionNet's inputs are kept in it).
// Throws InputError naming the shape when the basis is too small or a step fails.
template <typename Scalar = float>
PreparedShape prepare_shape(const Shape& shape, const GeomFmapsConfig& config);
// Same, with the shape's vertices replaced by V (a moved copy of shape.mesh.V: training's
// scaling and noise), keeping its basis and mass. What does not depend on V (the orientation
// operators, WKS and HKS inputs) is taken from `unmoved`, the shape's own preparation, when it
// is given, rather than computed again.
template <typename Scalar = float>
PreparedShape prepare_shape(const Shape& shape, const Eigen::MatrixXd& V, const GeomFmapsConfig& config,
                            const PreparedShape* unmoved = nullptr);

// The pyramid of the shape without any crop (for calibrate_neighbor_limits; KPConv).
Pyramid uncropped_pyramid(const Shape& shape, const GeomFmapsConfig& config);

// KPConv's input features of a level-0 point cloud: rows [1, x, y, z].
template <typename Scalar>
Matrix<Scalar> input_features(const Eigen::MatrixXd& points) {
  Matrix<Scalar> x(points.rows(), 4);
  x.col(0).setOnes();
  x.rightCols(3) = points.cast<Scalar>();
  return x;
}

// DiffusionNet's input features of a shape with vertices V (the mesh's, or a moved copy):
// WKS or HKS of its first config.diffusion.eigs eigenpairs, each column scaled to unit M-norm,
// or V itself (xyz). V by config.diffusion.in_channels().
Eigen::MatrixXd vertex_inputs(const Shape& shape, const Eigen::MatrixXd& V, const GeomFmapsConfig& config);

extern template PreparedShape prepare_shape<float>(const Shape&, const GeomFmapsConfig&);
extern template PreparedShape prepare_shape<double>(const Shape&, const GeomFmapsConfig&);
extern template PreparedShape prepare_shape<float>(const Shape&, const Eigen::MatrixXd&, const GeomFmapsConfig&,
                                                   const PreparedShape*);
extern template PreparedShape prepare_shape<double>(const Shape&, const Eigen::MatrixXd&, const GeomFmapsConfig&,
                                                    const PreparedShape*);

}  // namespace gfm::nn
