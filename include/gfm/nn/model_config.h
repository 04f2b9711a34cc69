// The configuration of a GeomFmaps model (docs/method.md): its feature extractor (the
// backbone: KPConv on the subsampled point cloud, or DiffusionNet on the mesh), the size and
// regularization of its functional-map layer, and its JSON form, which model files and
// training configurations hold.
#pragma once

#include <string>
#include <vector>

#include "gfm/nn/kpfcnn.h"
#include "gfm/pointcloud/pyramid.h"
#include "gfm/util/names.h"

namespace gfm::nn {

// The feature extractor.
enum class BackboneType {
  KPConv,        // "kpconv": KPFCNN on the grid-subsampled points, input [1, x, y, z] (the paper's)
  DiffusionNet,  // "diffusionnet": DiffusionNet blocks on the mesh's vertices (nn/diffusion_net.h)
};
// What the DiffusionNet backbone reads at each vertex.
enum class InputType {
  Wks,  // "wks": wave kernel signatures (intrinsic: the same in any pose, place or orientation)
  Hks,  // "hks": heat kernel signatures (intrinsic)
  Xyz,  // "xyz": the normalized vertex coordinates (the orientation matters)
};

}  // namespace gfm::nn

namespace gfm {
template <>
struct EnumNames<nn::BackboneType> {
  static constexpr const char* what = "backbone";
  static constexpr EnumName<nn::BackboneType> values[] = {{nn::BackboneType::KPConv, "kpconv"},
                                                          {nn::BackboneType::DiffusionNet, "diffusionnet"}};
};
template <>
struct EnumNames<nn::InputType> {
  static constexpr const char* what = "input feature type";
  static constexpr EnumName<nn::InputType> values[] = {
      {nn::InputType::Wks, "wks"}, {nn::InputType::Hks, "hks"}, {nn::InputType::Xyz, "xyz"}};
};
}  // namespace gfm

namespace gfm::nn {

// The DiffusionNet backbone's settings (DiffusionNet's defaults for correspondence).
struct DiffusionBackboneConfig {
  InputType input = InputType::Wks;
  int input_features = 128;  // WKS energies or HKS times (xyz: 3, whatever is given)
  int eigs = 100;            // eigenpairs of the diffusion and of the WKS / HKS (<= the stored basis)
  int width = 128;           // channels inside the blocks
  int blocks = 4;
  double dropout = 0.5;  // of each block's MLP, in training only
  // The number of input channels the network reads.
  int in_channels() const { return input == InputType::Xyz ? 3 : input_features; }
};

struct GeomFmapsConfig {
  BackboneType backbone = BackboneType::KPConv;
  NetworkConfig network;              // KPConv: widths (one per pyramid level), K, kernel seed, dl; and
                                      // out_features, the learned features of either backbone
  DiffusionBackboneConfig diffusion;  // DiffusionNet only
  int k = 30;                         // size of the functional map (k by k)
  double lambda = 1e-3;               // Laplacian regularization of the layer; 0 = the old (FMNet) layer
  double orient = 0;                  // relative weight of the orientation-preserving term (fmap.h
                                      // OrientedFmap); 0 = off, which is also what a model file without
                                      // the field (one written before the term existed) means
  int orient_features = 16;           // learned features whose orientation operators enter the term
                                      // (evenly spaced over the out_features columns)
  NeighborLimits limits;              // KPConv: per-level neighbour limits (calibrated on a dataset); empty = none
  int levels() const { return network.levels(); }
  bool kpconv() const { return backbone == BackboneType::KPConv; }
  // The eigenpairs a shape's stored basis must hold for this model.
  int eigs_needed() const { return kpconv() ? k : std::max(k, diffusion.eigs); }
};

// JSON text of a configuration, and back. The JSON holds the fields of its backbone only, and
// a KPConv configuration names no backbone (as the files written before there was a choice).
// from_json throws InputError naming `where` (a file, an option) and the field at fault;
// fields left out keep their defaults; a field of the other backbone is refused.
std::string config_to_json(const GeomFmapsConfig& config);
GeomFmapsConfig config_from_json(const std::string& json, const std::string& where);
// Every field name a configuration's JSON may hold, whatever its backbone.
std::vector<std::string> config_field_names();

}  // namespace gfm::nn
