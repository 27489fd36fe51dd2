// SPDX-License-Identifier: MIT
// screenlit (private) — the near field's depth: the object's height on a coarse grid, so that
// the light field is evaluated on the object's surface instead of the plane z = 0.
#pragma once

#include <vector>

#include "screenlit/light_field.h"

namespace screenlit {

/// The object's height (mm above the plane z = 0) on a gx × gy grid of pixels, from the
/// normals of photometric stereo under the plane's light field: least-squares integration of
/// the slopes −n_x/n_z, −n_y/n_z (capped at 6, i.e. 80°; pixels where PS fails carry no
/// weight), anchored at z = 0 at the image centre, where the plan put the object point.
/// `grid` holds every photo's samples at the grid's pixels: [light][(k·gx + j)·3 + c].
std::vector<double> EstimateHeights(const LightField& plane, const std::vector<float>& grid, size_t N, int gx, int gy,
                                    int W, int H, double pixel_mm);

}  // namespace screenlit
