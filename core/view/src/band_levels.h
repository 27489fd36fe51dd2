// SPDX-License-Identifier: MIT
// screenlit (internal) — coarser levels of a model band, shared by the viewer's pyramid
// (view_pyramid.cpp) and the published site's tiles (publish.cpp): 2×2 means of whatever
// members a band holds, normals unit again.
#pragma once

#include "screenlit/rexr.h"

namespace screenlit {

/// The normal member's vectors (when the band holds one) scaled to unit length; zero ones stay.
void RenormaliseNormals(RexrBand& b);

/// `half` = the 2×2 means of `band` (edge pixels: the means of those that exist), every member
/// `band` holds, normals renormalised: ceil(width/2) × ceil(rows/2), y0 = band.y0 / 2.
void HalveBand(const RexrBand& band, RexrBand& half);

}  // namespace screenlit
