// SPDX-License-Identifier: MIT
// screenlit — relighting a relightable under any light direction: HSH inside the sampled
// region, blended towards Lambert outside it (paper §5, eq. 3), band by band; the modes and
// their names. Whole regions and files in any mode (the enhancement modes too): render.h.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "screenlit/reflectance.h"
#include "screenlit/relightable.h"

namespace screenlit {

/// Height: the stored height layer (R = G = B = Z, in the file's height units), not a light.
/// Brdf: the physical model alone, Lambert with the albedo plus the reflectance layer's lobe (files
/// without one: Lambert). Relit and Hsh add the lobe too, in files that have one.
/// From Specular on: the enhancement modes (enhance.h), which need whole regions (render.h).
enum class RelightMode {
    Relit, Hsh, Lambert, Brdf, Normal, Albedo, Height,
    Specular, DiffuseGain, NormalUnsharp, ImageUnsharp, LuminanceUnsharp, CoefficientUnsharp, MultiLight
};
RelightMode ParseRelightMode(const std::string& name);  ///< Error on unknown names
/// Every mode, in the order the viewer's menu and the docs list them.
const std::vector<RelightMode>& AllRelightModes();
/// Error "PATH: …" when the file cannot give `mode` (height without a height layer): what every
/// reader checks before it relights, so the message is the same in relight, eval and the plugin.
void CheckRelightMode(const RexrHeader& h, RelightMode mode, const std::string& path);
const char* RelightModeName(RelightMode m);
/// Whether `m` is one of the RTI viewers' enhancement modes (Specular and after).
inline bool IsEnhancement(RelightMode m) { return m >= RelightMode::Specular; }

/// Blend weight α of the Lambertian model for light `l`: 0 inside the sampled region
/// (the spherical hull of the sampled lights; the zenith cone for files without one),
/// rising linearly to 1 over the blend width with the angular distance beyond it.
double BlendAlpha(const RexrHeader& h, Vec3 l);

/// One relit pixel p of a band: the HSH value with basis weights `w` (the band's terms),
/// blended by α into the Lambertian ρ·ndl, times `intensity`, into out[0..2]. The shared
/// per-pixel step of RelightBand and of eval's near-field relighting.
inline void RelitPixel(const RexrBand& b, size_t p, const double* w, double ndl, double alpha, float intensity,
                       float* out) {
    const size_t px = b.Pixels();
    for (int c = 0; c < 3; ++c) {
        double hsh = 0.0;
        if (alpha < 1.0)
            for (int k = 0; k < b.terms; ++k)
                hsh += w[k] * b.coeff[(size_t(k) * 3 + c) * px + p];
        const double lam = alpha > 0.0 ? b.albedo[size_t(c) * px + p] * ndl : 0.0;
        out[c] = intensity * float(alpha * lam + (1.0 - alpha) * hsh);
    }
}

/// Adds pixel p's lobe under unit light direction `d`, times `k` (the light's intensity and
/// visibility), into out[0..2]: k_s,c·k·BlinnPhongLobe(n, d, e). Needs the band's reflectance and
/// normal; a pixel without a lobe (exponent 0) adds nothing.
inline void AddLobe(const RexrBand& b, size_t p, Vec3 d, double k, float* out) {
    const size_t px = b.Pixels();
    const float e = b.reflectance[3 * px + p];
    if (!(e > 0.0f))
        return;
    const double s = k * BlinnPhongLobe(Vec3(b.normal[p], b.normal[px + p], b.normal[2 * px + p]), d, e);
    for (int c = 0; c < 3; ++c)
        out[c] += float(s * b.reflectance[size_t(c) * px + p]);
}

/// Whether relighting in `mode` adds the reflectance layer's lobe (files with one).
inline bool ModeAddsLobe(const RexrHeader& h, RelightMode mode) {
    return h.has_reflectance && (mode == RelightMode::Relit || mode == RelightMode::Hsh || mode == RelightMode::Brdf ||
                                 mode >= RelightMode::Specular);
}

/// The parts of a band (rexr.h) that RelightBand needs for light `l` and `mode`: the
/// coefficients (a compact file's planes) unless the mode is pure Lambert or a map, the normal
/// and albedo (and the horizon, in files with one) where the Lambertian model contributes (α > 0), only the map of a map mode; an
/// enhancement mode needs the planes, the normal and the albedo.
unsigned RelightParts(const RexrHeader& h, Vec3 l, RelightMode mode);
/// The same without the lobe's parts (what the HSH and Lambert terms need).
unsigned RelightPartsWithoutLobe(const RexrHeader& h, Vec3 l, RelightMode mode);

/// Relights one band into interleaved RGB (band.rows × width × 3), times `intensity`; the band
/// holds at least RelightParts (a compact band's planes are used as they are, never expanded).
/// Normal mode returns the unit normal XYZ; albedo mode the Lambertian albedo.
/// Display-encoded files (RexrHeader::DisplayEncoded) are clamped to [0, 1], as the RTI
/// viewers clamp to 0..255. Enhancement modes are refused (they need RelightRegion, render.h).
void RelightBand(const RexrHeader& h, const RexrBand& band, Vec3 l, RelightMode mode, double intensity,
                 float* rgb);

/// What a display file (PNG, JPEG, the viewer's canvas) shows of relit values, in place:
/// normals as (n + 1)/2, heights stretched from their range to 0..1, display-encoded files
/// (.rti/.ptm) as they are, everything else scene-linear → sRGB; clamped to [0, 1].
void EncodeForDisplay(const RexrHeader& h, RelightMode mode, float* rgb, size_t values);
/// The same, rounded to 8 bits (round(v·255)), into RGBA (alpha 255): exactly the codes of
/// EncodeForDisplay + rounding, without a pow per value (the viewer's repaint).
void EncodeForDisplay8(const RexrHeader& h, RelightMode mode, const float* rgb, size_t pixels, uint8_t* rgba);

/// A named view of a relightable image: what the OIIO plugin shows as a subimage.
struct RelightView {
    std::string name;
    Vec3 light;
    RelightMode mode;
};

/// Which standard views to list beyond the first (bits): the OIIO plugin's `views=`.
enum ViewSet : unsigned {
    kViewLight = 0,       // the requested light alone (one subimage): what pipelines expect
    kViewSweep = 1u << 0,  // 16 relit lights: 8 azimuths at zenith 30° and 60°
    kViewNormal = 1u << 1,
    kViewAlbedo = 1u << 2,
    kViewAll = kViewSweep | kViewNormal | kViewAlbedo,
};

/// Parses `light`, `all`, or a comma list of `sweep`, `normal`, `albedo` (and `light`, which
/// is always there); Error naming `what` otherwise.
unsigned ParseViewSet(const std::string& text, const std::string& what);

/// The standard views: 0 = the requested light and mode ("light"), then those of `set` in this
/// order: a sweep of 8 azimuths (0°, 45°, …) at zenith 30° and 60° ("az045_zen30", relit), the
/// normal map ("normal"), the albedo ("albedo").
std::vector<RelightView> StandardViews(Vec3 light, RelightMode mode, unsigned set = kViewAll);

}  // namespace screenlit
