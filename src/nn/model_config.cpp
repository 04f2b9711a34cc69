// The model configuration's JSON form and its checks (nn/model_config.h).
#include "gfm/nn/model_config.h"

#include <nlohmann/json.hpp>

#include "gfm/util/error.h"
#include "util/json_fields.h"

namespace gfm::nn {

namespace {

// The configuration's fields, in one list per part for both directions (util/json_fields.h):
// those of every model, then those of each backbone.
template <typename Config, typename Field>
void common_fields(Config& c, Field&& f) {
  f("out_features", c.network.out_features);
  f("k", c.k);
  f("lambda", c.lambda);
  f("orient", c.orient);
  f("orient_features", c.orient_features);
}

template <typename Config, typename Field>
void kpconv_fields(Config& c, Field&& f) {
  f("widths", c.network.widths);
  f("in_features", c.network.in_features);
  f("kernel_size", c.network.kernel_size);
  f("kernel_seed", c.network.kernel_seed);
  f("dl", c.network.dl);
  f("conv_limits", c.limits.conv);
  f("pool_limits", c.limits.pool);
}

template <typename Config, typename Field>
void diffusion_fields(Config& c, Field&& f) {
  f("input", c.diffusion.input);
  f("input_features", c.diffusion.input_features);
  f("diffusion_eigs", c.diffusion.eigs);
  f("diffusion_width", c.diffusion.width);
  f("diffusion_blocks", c.diffusion.blocks);
  f("dropout", c.diffusion.dropout);
}

template <typename Config, typename Field>
void backbone_fields(Config& c, bool kpconv, Field&& f) {
  if (kpconv)
    kpconv_fields(c, f);
  else
    diffusion_fields(c, f);
}

void check_kpconv(const GeomFmapsConfig& c, const std::string& where) {
  // Upper bounds well above any sensible model, so that a damaged or hostile configuration
  // is refused by name before the network allocates its weights.
  if (c.network.widths.empty()) throw InputError(where + ": 'widths' must list at least one level");
  if (c.network.widths.size() > 12)
    throw InputError(where + ": 'widths' lists " + std::to_string(c.network.widths.size()) + " levels (at most 12)");
  for (int w : c.network.widths)
    if (w < 8 || w > 8192 || w % 4 != 0)
      throw InputError(where + ": every width must be a multiple of 4 from 8 to 8192 (got " + std::to_string(w) + ")");
  if (c.network.in_features != 4) throw InputError(where + ": 'in_features' must be 4 ([1, x, y, z])");
  if (c.network.kernel_size < 1 || c.network.kernel_size > 200)
    throw InputError(where + ": 'kernel_size' must be from 1 to 200 (KPConv uses 15)");
  if (!(c.network.dl > 0 && c.network.dl <= 10))
    throw InputError(where + ": 'dl' must be in (0, 10] (unit-area shapes)");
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
}

void check_diffusion(const DiffusionBackboneConfig& d, const std::string& where) {
  if (d.input_features < 1 || d.input_features > 4096)
    throw InputError(where + ": 'input_features' must be from 1 to 4096");
  // WKS needs two eigenvalues above 0 to spread its energies between.
  if (d.eigs < 3 || d.eigs > 5000) throw InputError(where + ": 'diffusion_eigs' must be from 3 to 5000");
  if (d.width < 1 || d.width > 8192) throw InputError(where + ": 'diffusion_width' must be from 1 to 8192");
  if (d.blocks < 1 || d.blocks > 64) throw InputError(where + ": 'diffusion_blocks' must be from 1 to 64");
  if (!(d.dropout >= 0 && d.dropout < 1)) throw InputError(where + ": 'dropout' must be in [0, 1)");
}

}  // namespace

std::string config_to_json(const GeomFmapsConfig& c) {
  nlohmann::json j;
  auto write = [&](const char* key, const auto& value) { j[key] = json_field_value(value); };
  if (!c.kpconv()) write("backbone", c.backbone);
  common_fields(c, write);
  backbone_fields(c, c.kpconv(), write);
  return j.dump();
}

std::vector<std::string> config_field_names() {
  GeomFmapsConfig c;
  std::vector<std::string> names = {"backbone"};
  auto name = [&](const char* key, const auto&) { names.emplace_back(key); };
  common_fields(c, name);
  kpconv_fields(c, name);
  diffusion_fields(c, name);
  return names;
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
  read_json_field(j, "backbone", c.backbone, where);
  auto read = [&](const char* key, auto& value) { read_json_field(j, key, value, where); };
  common_fields(c, read);
  backbone_fields(c, c.kpconv(), read);
  backbone_fields(c, !c.kpconv(), [&](const char* key, const auto&) {
    if (j.contains(key))
      throw InputError(where + ": field '" + key + "' is not one of the " + enum_name(c.backbone) +
                       " backbone's (set 'backbone' to the other one, or remove the field)");
  });
  if (c.network.out_features < 1 || c.network.out_features > 4096)
    throw InputError(where + ": 'out_features' must be from 1 to 4096");
  if (c.k < 1 || c.k > 5000) throw InputError(where + ": 'k' must be from 1 to 5000");
  if (!(c.lambda >= 0 && c.lambda <= 1e6)) throw InputError(where + ": 'lambda' must be in [0, 1e6]");
  if (!(c.orient >= 0 && c.orient <= 1e6)) throw InputError(where + ": 'orient' must be in [0, 1e6]");
  if (c.orient_features < 1 || c.orient_features > 4096)
    throw InputError(where + ": 'orient_features' must be from 1 to 4096");
  if (c.kpconv())
    check_kpconv(c, where);
  else
    check_diffusion(c.diffusion, where);
  return c;
}

}  // namespace gfm::nn
