// The model file: trained weights (and, for a checkpoint, the optimizer state) on disk.
//
// Layout (all integers little-endian):
//   offset  size  field
//   0       8     magic "GFMMODEL"
//   8       4     uint32 format version (1; 2 for a model of another backbone than KPConv)
//   12      8     uint64 manifest length L in bytes
//   20      8     uint64 FNV-1a 64 checksum of the manifest bytes
//   28      L     manifest: UTF-8 JSON object (below)
//   28+L    P     payload: raw little-endian arrays, P = manifest "payload"."bytes"
// and nothing after the payload.
//
// Manifest:
//   { "format": "gfm-model", "version": 1 or 2, "scalar": "float32",
//     "config": { ...user configuration, any JSON object... },
//     "tensors": [ {"name", "rows", "cols", "offset"} ... ],   offset in float32 elements
//                                                              into the weight buffer
//     "weights": {"offset", "bytes"},                           float32[n], n = sum rows*cols
//     "constants": [ {"name", "rows", "cols", "dtype": "float64", "offset", "bytes"} ... ],
//     "optimizer": {"kind", "step",                             only in checkpoints
//                   "arrays": [ {"name", "dtype": "float32"|"float64", "offset", "bytes"} ... ]},
//     "payload": {"bytes", "fnv1a64": "16 hex digits"} }
// Section offsets and lengths are in bytes from the start of the payload. The payload holds
// the weight buffer (first), then each constant (row-major), then each optimizer array.
// Tensors are row-major rows by cols blocks and tile the weight buffer in order (tensor i
// starts where tensor i-1 ends), exactly as in a ParamLayout.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "gfm/nn/optim.h"
#include "gfm/nn/params.h"
#include "gfm/util/error.h"

namespace gfm::nn {

// One tensor of the weight buffer: a rows by cols row-major block at `offset` (in scalars).
struct TensorInfo {
  std::string name;
  Eigen::Index rows = 0;
  Eigen::Index cols = 0;
  std::size_t offset = 0;
};

// The contents of a model file, in memory.
//  config_json: the user configuration, a JSON object as text ("{}" when there is none).
//    load_model returns it in compact form (same JSON value; spacing is not kept).
//  tensors, weights: the flat float32 buffer and its named tensors (see the file layout).
//  constants: named double matrices that are not trained (for example the kernel points
//    of each KPConv layer); stored bit-exactly.
//  optimizer: the optimizer state, present in training checkpoints.
//  path: the file it was loaded from (set by load_model; used in error messages).
struct ModelFile {
  std::uint32_t version = 1;  // the format version (1, or 2: a backbone other than KPConv)
  std::string config_json = "{}";
  std::vector<TensorInfo> tensors;
  std::vector<float> weights;
  std::map<std::string, Eigen::MatrixXd> constants;
  std::optional<OptimizerState> optimizer;
  std::string path;
};

// The tensor list of a layout, in layout order.
std::vector<TensorInfo> tensor_infos(const ParamLayout& layout);

// Writes `model` to `path` atomically (temporary file in the same folder, renamed into
// place), replacing any existing file. Throws InputError naming the path when the folder
// does not exist or the write fails, and InputError when the model is not
// consistent (config not a JSON object, tensors not tiling the weights, duplicate names,
// NaN or Inf values); nothing is written then.
void save_model(const std::string& path, const ModelFile& model);

// Reads a model file. Throws InputError, naming the file and the problem, when it is
// missing, is not a gfm model file, has an unsupported version, is truncated (header,
// manifest or payload section), is corrupted (checksum mismatch), has a manifest that is
// not valid JSON or lacks fields, has tensors inconsistent with the weight buffer, or has
// NaN/Inf values (naming the tensor).
ModelFile load_model(const std::string& path);

// Checks that the model's tensors are exactly the layout's: same names and shapes, in the
// same order. Throws InputError naming the file and the first mismatching tensor, with the
// expected and the found shape.
void check_layout(const ModelFile& model, const ParamLayout& layout);

// A model holding `values` (layout.size() scalars, rounded to float) with the layout's
// tensors and the given configuration.
template <typename Scalar>
ModelFile make_model_file(const ParamLayout& layout, const Scalar* values, const std::string& config_json = "{}") {
  ModelFile m;
  m.config_json = config_json;
  m.tensors = tensor_infos(layout);
  m.weights.resize(layout.size());
  for (std::size_t i = 0; i < layout.size(); ++i) m.weights[i] = static_cast<float>(values[i]);
  return m;
}

// Copies the model's weights into `values` (layout.size() scalars) after check_layout.
template <typename Scalar>
void copy_weights(const ModelFile& model, const ParamLayout& layout, Scalar* values) {
  check_layout(model, layout);
  for (std::size_t i = 0; i < layout.size(); ++i) values[i] = static_cast<Scalar>(model.weights[i]);
}

}  // namespace gfm::nn
