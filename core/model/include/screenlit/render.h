// SPDX-License-Identifier: MIT
// screenlit — relighting whole regions and files in any mode, the enhancement modes included:
// what `relight`, the OIIO plugin, the viewer and the evaluation tools call. The per-band
// physics is relight.h's, the enhancement filters enhance.h's; this joins them.
#pragma once

#include "screenlit/enhance.h"
#include "screenlit/image_io.h"
#include "screenlit/relight.h"

namespace screenlit {

/// A whole region (band = every row of it, holding RelightParts) in any mode, enhancement
/// modes included: their filters see the region's pixels only. RelightBand for the others.
void RelightRegion(const RexrHeader& h, const RexrBand& band, Vec3 l, RelightMode mode, const ModeParams& params,
                   double intensity, float* rgb);

/// Relights a whole file (streamed band by band into the output image). An enhancement mode
/// reads the whole file's parts first (4·(K + 6) bytes a pixel for a compact file).
Image RelightFile(RelightableReader& reader, Vec3 l, RelightMode mode, double intensity = 1.0,
                  const ModeParams& params = ModeParams());

}  // namespace screenlit
