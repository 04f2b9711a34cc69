#include "gfm/nn/geomfmaps.h"

#include <nlohmann/json.hpp>

#include "gfm/mesh/orientation.h"
#include "gfm/util/error.h"
#include "util/json_fields.h"

namespace gfm::nn {

namespace {

// The configuration's fields, in one list for both directions (util/json_fields.h).
template <typename Config, typename Field>
void for_each_field(Config& c, Field&& f) {
  f("widths", c.network.widths);
  f("in_features", c.network.in_features);
  f("out_features", c.network.out_features);
  f("kernel_size", c.network.kernel_size);
  f("kernel_seed", c.network.kernel_seed);
  f("dl", c.network.dl);
  f("k", c.k);
  f("lambda", c.lambda);
  f("orient", c.orient);
  f("orient_features", c.orient_features);
  f("conv_limits", c.limits.conv);
  f("pool_limits", c.limits.pool);
}

}  // namespace

std::string config_to_json(const GeomFmapsConfig& c) {
  nlohmann::json j;
  for_each_field(c, [&](const char* key, const auto& value) { j[key] = json_field_value(value); });
  return j.dump();
}

GeomFmapsConfig config_from_json(const std::string& text, const std::string& where) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(where + ": not valid JSON (" + e.what() + ")");
  }
  if (!j.is_object()) throw InputError(where + ": the configuration must be a JSON object");
  GeomFmapsConfig c;
  for_each_field(c, [&](const char* key, auto& value) { read_json_field(j, key, value, where); });
  // Upper bounds well above any sensible model, so that a damaged or hostile configuration
  // is refused by name before the network allocates its weights.
  if (c.network.widths.empty()) throw InputError(where + ": 'widths' must list at least one level");
  if (c.network.widths.size() > 12)
    throw InputError(where + ": 'widths' lists " + std::to_string(c.network.widths.size()) + " levels (at most 12)");
  for (int w : c.network.widths)
    if (w < 8 || w > 8192 || w % 4 != 0)
      throw InputError(where + ": every width must be a multiple of 4 from 8 to 8192 (got " + std::to_string(w) + ")");
  if (c.network.out_features < 1 || c.network.out_features > 4096)
    throw InputError(where + ": 'out_features' must be from 1 to 4096");
  if (c.network.in_features != 4) throw InputError(where + ": 'in_features' must be 4 ([1, x, y, z])");
  if (c.network.kernel_size < 1 || c.network.kernel_size > 200)
    throw InputError(where + ": 'kernel_size' must be from 1 to 200 (KPConv uses 15)");
  if (!(c.network.dl > 0 && c.network.dl <= 10))
    throw InputError(where + ": 'dl' must be in (0, 10] (unit-area shapes)");
  if (c.k < 1 || c.k > 5000) throw InputError(where + ": 'k' must be from 1 to 5000");
  if (!(c.lambda >= 0 && c.lambda <= 1e6)) throw InputError(where + ": 'lambda' must be in [0, 1e6]");
  if (!(c.orient >= 0 && c.orient <= 1e6)) throw InputError(where + ": 'orient' must be in [0, 1e6]");
  if (c.orient_features < 1 || c.orient_features > 4096)
    throw InputError(where + ": 'orient_features' must be from 1 to 4096");
  for (const auto* list : {&c.limits.conv, &c.limits.pool})
    for (int n : *list)
      if (n < 1 || n > 10000)
        throw InputError(where + ": '" + (list == &c.limits.conv ? "conv" : "pool") +
                         "_limits' entries must be from 1 to 10000 neighbours (got " + std::to_string(n) + ")");
  const size_t L = c.network.widths.size();
  if (!c.limits.conv.empty() && c.limits.conv.size() != L)
    throw InputError(where + ": 'conv_limits' needs one entry per level (" + std::to_string(L) + ")");
  if (!c.limits.pool.empty() && c.limits.pool.size() + 1 != L)
    throw InputError(where + ": 'pool_limits' needs one entry per level but the last (" + std::to_string(L - 1) + ")");
  return c;
}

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

}  // namespace

PreparedShape prepare_shape(const Shape& shape, const GeomFmapsConfig& config) {
  return prepare_shape(shape, shape.mesh.V, config);
}

PreparedShape prepare_shape(const Shape& shape, const Eigen::MatrixXd& V, const GeomFmapsConfig& config,
                            const SpectralOrientation* orientation) {
  check_basis(shape, config.k);
  if (V.rows() != shape.mesh.V.rows() || V.cols() != 3)
    throw InputError("prepare_shape: " + shape.name + ": moved vertices of the wrong size");
  PreparedShape p;
  p.name = shape.name;
  try {  // the subsampling and the pyramid know points, not shapes: their messages get the shape's label
    p.sub = subsample_shape(V, shape.basis.evecs.leftCols(config.k), shape.mass, config.network.dl);
    p.pyramid = build_pyramid(p.sub.points, pyramid_options(config, true));
  } catch (const InputError& e) {
    throw InputError(shape.label() + ": " + e.what());
  }
  p.evals = shape.basis.evals.head(config.k);
  if (config.orient > 0) p.orientation = orientation ? *orientation : shape_orientation(shape, config.k);
  return p;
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

// The model's members for float (training and matching) and double (gradient tests);
// include/gfm/nn/geomfmaps.h declares them extern.
template class GeomFmaps<float>;
template class GeomFmaps<double>;

}  // namespace gfm::nn
