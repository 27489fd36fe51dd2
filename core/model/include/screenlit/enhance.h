// SPDX-License-Identifier: MIT
// screenlit — the RTI viewers' enhancement modes (specular enhancement, diffuse gain, the
// unsharp masks, static multi-light detail), defined on our model: the relit HSH/Lambert
// blend, the photometric-stereo normal and the albedo (docs/viewer.md has the formulas).
// One implementation for `relight --mode`, the OIIO plugin and `screenlit view`, so the
// three give the same pixels for the same settings.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "screenlit/relight.h"

namespace screenlit {

/// The parameters of the enhancement modes, with the RTI viewers' defaults. `gain` has a
/// default per mode (diffuse-gain 2, the unsharp masks 1): a negative value here means "the mode's".
struct ModeParams {
    double kd = 0.4;    ///< specular: diffuse weight, 0–1
    double ks = 0.7;    ///< specular: specular weight, 0–1
    double exp = 75.0;  ///< specular: highlight exponent, 1–150
    double gain = -1.0; ///< diffuse-gain 1–10 (2); normal/image/luminance unsharp 0.01–4 (1); coefficient unsharp 0.01–6 (1); < 0: the mode's default
    double env = 0.5;   ///< normal-unsharp: environment (ambient) term, 0.1–2
    int samples = 25;   ///< multi-light: candidate lights, 9, 25 or 49
    int tile = 8;       ///< multi-light: tile size in pixels, 8, 16 or 32
};


/// A parameter of a mode: its name, range and default (what the viewer's sliders show).
struct ModeParamSpec {
    std::string name;
    double lo, hi, value;
};
/// The parameters `mode` uses, in the order the viewer shows them, with the defaults of `p`.
std::vector<ModeParamSpec> ModeParamSpecs(RelightMode mode, const ModeParams& p = ModeParams());
/// Their names.
std::vector<std::string> ModeParamNames(RelightMode mode);

/// Sets one parameter by name ("kd", "ks", "exp", "gain", "env", "samples", "tile"), checked
/// against the mode's range; Error "WHAT: …" for an unknown name, a parameter the mode does
/// not use, or a value out of range.
void SetModeParam(ModeParams& p, RelightMode mode, const std::string& name, const std::string& value,
                  const std::string& what);
/// Every key of `keys` that names a mode parameter, through SetModeParam; other keys are ignored.
void SetModeParams(ModeParams& p, RelightMode mode, const std::map<std::string, std::string>& keys,
                   const std::string& what);
/// The value `mode` uses for parameter `name` (gain resolved to the mode's default).
double ModeParamValue(const ModeParams& p, RelightMode mode, const std::string& name);
/// "ks=0.7&exp=75" for the parameters `mode` uses (empty for the plain modes): what the
/// plugin's file name, the viewer's URL and the snapshot's metadata carry.
std::string ModeParamString(const ModeParams& p, RelightMode mode);

/// What an enhancement reads besides its renders: the region's normal and albedo, planar
/// ([axis][pixel], W×H), either may be null when the mode does not use it (EnhanceParts).
struct RegionMaps {
    int width = 0, height = 0;
    const float* normal = nullptr;
    const float* albedo = nullptr;
};
/// The map parts (kPartNormal, kPartAlbedo) `mode` reads.
unsigned EnhanceParts(RelightMode mode);

/// Renders the region relit (the blend, RelightMode::Relit, intensity 1) under `l` into
/// interleaved RGB, W×H×3.
using RelitRender = std::function<void(Vec3 l, float* rgb)>;

/// The enhanced image of a region (W×H, interleaved RGB) under light `l`, times `intensity`:
/// `render` gives the relit images it builds on (once, or once per candidate light for
/// multi-light). Neighbourhood filters use the region's own pixels (edges clamped).
/// Display-encoded files clamp to [0, 1], as their relit values do.
void Enhance(const RexrHeader& h, const RegionMaps& maps, Vec3 l, RelightMode mode, const ModeParams& p,
             double intensity, const RelitRender& render, float* rgb);

/// The candidate lights of static multi-light detail enhancement: a √samples × √samples grid
/// on the projected disc, its corners at the sampled cone (capped at 60°), the zenith at its centre.
std::vector<Vec3> MultiLightCandidates(const RexrHeader& h, int samples);

/// An n-pass box blur of radius r (a (2r+1)² box) of a planar W×H image of `channels` planes,
/// in place, edges clamped.
void BoxBlur(float* planes, int channels, int width, int height, int radius, int passes);

}  // namespace screenlit
