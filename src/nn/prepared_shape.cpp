// Preparing a shape for the learned model (nn/prepared_shape.h).
#include "gfm/nn/prepared_shape.h"

#include "gfm/mesh/orientation.h"
#include "gfm/spectral/descriptors.h"
#include "gfm/util/error.h"

namespace gfm::nn {

namespace {

PyramidOptions pyramid_options(const GeomFmapsConfig& config, bool crop) {
  PyramidOptions o;
  o.dl = config.network.dl;
  o.levels = config.levels();
  if (crop) o.limits = config.limits;
  return o;
}

void check_basis(const Shape& shape, int k) {
  if (shape.basis.size() < k)
    throw InputError(shape.label() + ": the basis has " + std::to_string(shape.basis.size()) +
                     " eigenpairs, the model needs k = " + std::to_string(k));
}

void check_basis(const Shape& shape, const GeomFmapsConfig& config) {
  if (config.kpconv() || shape.basis.size() >= config.eigs_needed()) return check_basis(shape, config.k);
  throw InputError(shape.label() + ": the basis has " + std::to_string(shape.basis.size()) +
                   " eigenpairs, the model needs " + std::to_string(config.eigs_needed()) + " (k = " +
                   std::to_string(config.k) + ", diffusion_eigs = " + std::to_string(config.diffusion.eigs) + ")");
}

// The first k eigenfunctions as they are, for a backbone that reads every vertex.
SubsampledShape every_vertex(const Shape& shape, const Eigen::MatrixXd& V, int k) {
  SubsampledShape sub;
  sub.points = V;
  sub.Phi_sub = shape.basis.evecs.leftCols(k);
  sub.MPhi_sub = shape.mass.asDiagonal() * sub.Phi_sub;
  sub.assignment = Eigen::VectorXi::LinSpaced(V.rows(), 0, static_cast<int>(V.rows()) - 1);
  return sub;
}

}  // namespace

template <typename Scalar>
PreparedShape prepare_shape(const Shape& shape, const GeomFmapsConfig& config) {
  return prepare_shape<Scalar>(shape, shape.mesh.V, config);
}

template <typename Scalar>
PreparedShape prepare_shape(const Shape& shape, const Eigen::MatrixXd& V, const GeomFmapsConfig& config,
                            const PreparedShape* unmoved) {
  check_basis(shape, config);
  if (V.rows() != shape.mesh.V.rows() || V.cols() != 3)
    throw InputError("prepare_shape: " + shape.name + ": moved vertices of the wrong size");
  PreparedShape p;
  p.name = shape.name;
  try {  // the steps below know points or meshes, not shapes: their messages get the shape's label
    if (config.kpconv()) {
      p.sub = subsample_shape(V, shape.basis.evecs.leftCols(config.k), shape.mass, config.network.dl);
      p.pyramid = build_pyramid(p.sub.points, pyramid_options(config, true));
    } else {
      p.sub = every_vertex(shape, V, config.k);
      const SurfaceInputs<Scalar>* same = unmoved ? unmoved->surface<Scalar>() : nullptr;
      const bool reuse = same && config.diffusion.input != InputType::Xyz && same->input == config.diffusion.input &&
                         same->features.cols() == config.diffusion.in_channels();
      auto surface = std::make_shared<SurfaceInputs<Scalar>>(
          SurfaceInputs<Scalar>{SurfaceOperators<Scalar>(shape, V, config.diffusion.eigs),
                                reuse ? same->features : Matrix<Scalar>(vertex_inputs(shape, V, config).cast<Scalar>()),
                                config.diffusion.input});
      if constexpr (std::is_same_v<Scalar, float>)
        p.surface32 = std::move(surface);
      else
        p.surface64 = std::move(surface);
    }
  } catch (const InputError& e) {
    throw InputError(shape.label() + ": " + e.what());
  }
  p.evals = shape.basis.evals.head(config.k);
  if (config.orient > 0)
    p.orientation =
        unmoved && unmoved->orientation.k() == config.k ? unmoved->orientation : shape_orientation(shape, config.k);
  return p;
}

Eigen::MatrixXd vertex_inputs(const Shape& shape, const Eigen::MatrixXd& V, const GeomFmapsConfig& config) {
  const DiffusionBackboneConfig& d = config.diffusion;
  if (d.input == InputType::Xyz) return V;
  check_basis(shape, d.eigs);
  Eigen::MatrixXd F = d.input == InputType::Wks ? wave_kernel_signature(shape.basis, d.input_features, d.eigs)
                                                : heat_kernel_signature(shape.basis, d.input_features, d.eigs);
  normalize_descriptor_columns(F, shape.mass);
  return F;
}

SpectralOrientation shape_orientation(const Shape& shape, int k) {
  check_basis(shape, k);
  const FaceOrientation faces = orient_faces(shape.mesh, shape.label());
  return SpectralOrientation(shape.mesh, shape.basis.evecs.leftCols(k), faces.sign);
}

Pyramid uncropped_pyramid(const Shape& shape, const GeomFmapsConfig& config) {
  const GridSubsample sub = grid_subsample(shape.mesh.V, config.network.dl);
  return build_pyramid(sub.points, pyramid_options(config, false));
}

template PreparedShape prepare_shape<float>(const Shape&, const GeomFmapsConfig&);
template PreparedShape prepare_shape<double>(const Shape&, const GeomFmapsConfig&);
template PreparedShape prepare_shape<float>(const Shape&, const Eigen::MatrixXd&, const GeomFmapsConfig&,
                                            const PreparedShape*);
template PreparedShape prepare_shape<double>(const Shape&, const Eigen::MatrixXd&, const GeomFmapsConfig&,
                                             const PreparedShape*);

}  // namespace gfm::nn
