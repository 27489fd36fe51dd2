// SPDX-License-Identifier: MIT
// screenlit — how well a relightable image predicts photos it was not fitted to: RMSE
// (0–255 scale of linear values) per zenith-angle bin. Used by `eval` and `study`.
#pragma once

#include <string>
#include <vector>

#include "screenlit/light_set.h"
#include "screenlit/photo_stack.h"
#include "screenlit/progress.h"
#include "screenlit/image_io.h"
#include "screenlit/relight.h"

namespace screenlit {

struct ZenithBin {
    double lo = 0, hi = 0;       ///< degrees; a light belongs to the bin if lo ≤ θ < hi (hi = 90 closes)
    double sq = 0;               ///< sum of squared errors (0–255 units)
    size_t values = 0, lights = 0;
    double Rmse() const;         ///< NaN when empty
};

/// 10° bins from 0 to 90 (the last closed at 90).
std::vector<ZenithBin> DecadeBins();
/// 10° bins aligned at `split` on both sides (…, split−10…split, split…split+10, …); a
/// leftover of under 10° at either end joins its neighbour (45: 0–15, 15–25, 25–35,
/// 35–45, 45–55, 55–65, 65–75, 75–90).
std::vector<ZenithBin> SplitBins(double split_deg);

/// How a comparison treats the photos' clipped values: `censor` (the default) takes a value at the
/// photo's clip level (PhotoStack::ClipLevel: a camera records nothing brighter) as "at least
/// this", so a relit value above it is no error — a highlight brighter than the camera could
/// record is not wrong for being bright; off, as any other value. `clipped` counts them.
struct EvalOptions {
    bool censor = true;
    size_t clipped = 0, values = 0;  ///< out: the photos' values at their clip level, and all
};

/// Relights `rexr` under every light of `test`, compares with its photos (decoded as
/// `enc`, or by `decode` when given; black frame subtracted, divided by intensity) and
/// accumulates into `bins`. Returns the overall RMSE.
double EvaluateRelit(RelightableReader& rexr, const LightSet& test, RelightMode mode, InputEncoding enc,
                     std::vector<ZenithBin>& bins, const ProgressFn& progress = nullptr,
                     const PixelDecode* decode = nullptr, EvalOptions* eval = nullptr);

}  // namespace screenlit
