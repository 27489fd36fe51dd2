// SPDX-License-Identifier: MIT
// screenlit — cast shadows for the Lambertian term beyond the sampled region: a horizon map of
// the height integrated from the normals (the elevation above which each pixel sees the sky, per
// azimuth; Max 1988, "Horizon mapping"), stored in the .rexr's horizon part, and the visibility
// of a light looked up from it (docs/format.md, "Cast shadows").
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "screenlit/vec3.h"

namespace screenlit {

constexpr int kHorizonAzimuths = 16;          ///< azimuths a fit stores (22.5° apart)
constexpr double kHorizonStepDeg = 0.5;       ///< stored elevations are multiples of this
constexpr double kShadowSoftnessDeg = 4.0;    ///< the visibility ramps over this much elevation
constexpr double kHorizonTolerancePx = 0.5;   ///< an occluder must rise this far above the ray

/// The horizon map of a height field z (W·H, row-major, top row first, in pixels; rows run down
/// the image, y up): for azimuth a (angle 360°·a/azimuths from +x towards +y, as light
/// directions), out[a·W·H + p] = the elevation in degrees of the highest point of the field seen
/// from pixel p in that direction, max over q ahead of atan((z(q) − z(p) − tolerance)/|q − p|),
/// clamped to [0, 90) and rounded to multiples of kHorizonStepDeg, as the code
/// out[a·W·H + p] = elevation / kHorizonStepDeg (0–179). The points ahead are the
/// pixels on the digital line from p in that direction, as far as the image goes; exact over them
/// (the upper convex hull of the line's profile, O(W·H) per azimuth). Non-finite heights are
/// treated as −∞ (never occlude). Runs on every core.
void HorizonMap(const float* z, int W, int H, int azimuths, double tolerance_px, uint8_t* out);

/// Where light `l` (any length, z > 0) falls in a horizon map: its two neighbouring azimuths,
/// the weight of the second, its elevation. Overhead (no horizontal part): always visible.
struct ShadowLookup {
    int a0 = 0, a1 = 0;
    float t = 0.0f;
    float elevation_deg = 90.0f;
    float softness_deg = float(kShadowSoftnessDeg);
    bool overhead = true;
};
ShadowLookup LookupShadow(Vec3 l, int azimuths, double softness_deg);


/// Visibility in [0, 1] of the light for a pixel whose horizon elevations (per azimuth) are
/// hz[a·stride]: the horizon interpolated linearly between the two azimuths, then
/// clamp((elevation − horizon)/softness + 1/2, 0, 1).
inline float ShadowVisibility(const ShadowLookup& s, const float* hz, size_t stride) {
    if (s.overhead)
        return 1.0f;
    const float hor = (1.0f - s.t) * hz[size_t(s.a0) * stride] + s.t * hz[size_t(s.a1) * stride];
    const float v = (s.elevation_deg - hor) / s.softness_deg + 0.5f;
    return v <= 0.0f ? 0.0f : v >= 1.0f ? 1.0f : v;
}

}  // namespace screenlit
