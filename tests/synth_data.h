// The small synthetic dataset the tools' tests train and match on.
#pragma once

#include <string>

#include "gfm/data/synth.h"

namespace gfm::test {

// A dataset folder (off/, corres/, splits/) of num_shapes synthetic shapes of about 200
// vertices each, num_test of them in the test split; written to `folder`, which is returned.
inline std::string write_small_dataset(const std::string& folder, int num_shapes, int num_test) {
  SynthOptions so;
  so.num_shapes = num_shapes;
  so.num_test = num_test;
  so.base_levels = 3;
  so.edge_length = 0.08;
  so.num_samples = 200;
  write_synth_dataset(folder, make_synth_family(so), so.num_test);
  return folder;
}

}  // namespace gfm::test
