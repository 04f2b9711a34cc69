#include "gfm/match/refine.h"

#include <algorithm>
#include <chrono>
#include <string>

#include "gfm/fmaps/pointmap.h"
#include "gfm/fmaps/zoomout.h"
#include "gfm/util/error.h"
#include "util/clock.h"
#include "util/finite.h"

namespace gfm {

void validate_zoomout_samples(const MatchOptions& o) {
  if (!o.zoomout) return;
  if (o.zoomout_samples < kZoomOutAutoSamples)
    throw InputError("--zoomout-samples " + std::to_string(o.zoomout_samples) +
                     ": expected auto, 0 or a positive count");
  if (o.zoomout_samples > 0 && o.zoomout_samples < o.schedule.k1)
    throw InputError("--zoomout-samples " + std::to_string(o.zoomout_samples) + " is below ZoomOut's k1 = " +
                     std::to_string(o.schedule.k1) + ": the fit needs at least one sample per basis function");
}

void refine_match(MatchResult& r, const Shape& s1, const Shape& s2, const MatchOptions& o, const ProgressFn& progress) {
  require_finite(r.C21_init, "the functional map");
  const auto t0 = std::chrono::steady_clock::now();
  if (o.zoomout) {
    validate_zoomout_samples(o);
    r.zoomout_samples = resolve_zoomout_samples(o.zoomout_samples, s2.num_vertices(), s1.num_vertices());
    if (std::max(s1.num_vertices(), s2.num_vertices()) <= r.zoomout_samples)
      r.zoomout_samples = 0;  // both whole: exact
    const ZoomOutResult z = zoomout(r.C21_init, s2.basis.evecs, s1.basis.evecs, s1.mass, s2.mesh.V, s1.mesh.V,
                                    o.schedule, r.zoomout_samples, [&](int it, int total) {
                                      if (progress) progress("zoomout", it, total);
                                    });
    r.C21 = z.C;
    r.T12 = z.T;
  } else {
    r.C21 = r.C21_init;
    r.T12 = pointmap_from_fmap(r.C21, s2.basis.evecs, s1.basis.evecs);
  }
  r.seconds_zoomout = seconds_since(t0);
}

}  // namespace gfm
