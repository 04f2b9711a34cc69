// The refinement stage that both matching pipelines end with (pipeline.h, learned.h):
// ZoomOut from the initial functional map, or the point map of that map (method.md,
// "Matching and refinement").
#pragma once

#include "gfm/match/options.h"
#include "gfm/spectral/shape.h"

namespace gfm {

// The last stage of both pipelines: from r.C21_init, ZoomOut (options.zoomout, with
// options.schedule, options.zoomout_samples) or the point map of C21_init; fills r.C21, r.T12,
// r.zoomout_samples and r.seconds_zoomout.
void refine_match(MatchResult& r, const Shape& source, const Shape& target, const MatchOptions& options,
                  const ProgressFn& progress = nullptr);

// Throws InputError when options.zoomout_samples is neither kZoomOutAutoSamples, 0 nor at
// least the schedule's k1 (both pipelines check it; the tools before reading any shape).
void validate_zoomout_samples(const MatchOptions& options);

}  // namespace gfm
