// SPDX-License-Identifier: MIT
// screenlit — the relightable image as the model layer sees it, whatever file holds it: its
// header (the model, the sampled region, the optional layers), the bands of per-pixel data
// readers fill and writers take, the parts a band can hold, and the reader interface every
// format implements (.rexr in formats/, .rti, .ptm, relight web folders). docs/format.md.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "screenlit/vec3.h"

namespace screenlit {


constexpr int kRexrMaxDimension = 65536;
constexpr int kRexrMaxHeightGrid = 1024;   ///< per side, of screenlit:heightGridSize
constexpr int kRexrMaxComponents = 64;     ///< K of the compact layout
constexpr int kRexrOverviewSide = 1280;    ///< an overview's larger side is at most this

/// The horizon part's level of a width × height image: the smallest L ≥ 0 whose
/// ceil(width/2^L) × ceil(height/2^L) grid has at most kRexrHorizonPixels pixels (12 MP: 1).
constexpr int64_t kRexrHorizonPixels = int64_t(1) << 22;
int RexrHorizonLevel(int width, int height);

/// The overview level of a width × height image: 0 when both sides are ≤ kRexrOverviewSide, else
/// the smallest L ≥ 2 with ceil(side/2^L) ≤ kRexrOverviewSide (at most 1/16 more pixels).
int RexrOverviewLevel(int width, int height);

/// The compact layout's coefficient model (docs/format.md, "The compact layout"): for a pixel
/// with stored albedo ρ and planes p_1..p_K, the HSH coefficients of channel c are
///   c_{t,c} = χ_c · (mean_{t,c} + Σ_k p_k · basis_{k,t,c}),
///   χ_c = (ρ⁺_c + ε) / (sqrt(mean_c ρ⁺_c²) + ε),  ρ⁺ = max(ρ, 0), ε = chroma_epsilon:
/// a per-image principal-component basis of the coefficient vectors with the pixel's colour
/// (from its albedo) factored out. Every stored value is quantised to a power-of-two step.
struct CompactModel {
    int components = 0;              ///< K, 1..kRexrMaxComponents
    std::vector<float> mean;         ///< 3T values, [t·3 + c]
    std::vector<float> basis;        ///< K·3T values, [k][t·3 + c]
    float step = 0.0f;               ///< the planes' quantisation step (a power of two)
    float albedo_step = 0.0f;        ///< the albedo's (a power of two; 0 = not quantised)
    float normal_step = 0.0f;        ///< the normal's (a power of two; 0 = not quantised)
    float chroma_epsilon = 1.0f / 64.0f;
    float rmse_added = 0.0f;         ///< measured by the writer: relit RMSE (0–255) the layout adds at the sampled lights
};

/// relight's PCA light bases (RexrHeader::basis "rbf" or "bilinear"; read from relight web
/// folders only, docs/interop.md): one light function per plane P = 0..planes and colour k,
/// tabulated at `samples` light samples as values[(P·samples + s)·3 + k]; P = 0 is the mean
/// image's (in [0, 1] units), P ≥ 1 the principal components'. Term P·3 + k of the model is
/// that function interpolated at the light: RBF (Gaussians of width sigma around `lights`,
/// as the file gives them, renormalised over those above 1/1000) or bilinear on the
/// octahedral grid of side `resolution`.
struct TabulatedLightBasis {
    int planes = 0;
    int samples = 0;
    std::vector<float> values;
    std::vector<Vec3> lights;  ///< rbf
    double sigma = 0.125;      ///< rbf
    int resolution = 0;        ///< bilinear
};

struct RexrHeader {
    int width = 0, height = 0;
    int order = 2;                     ///< HSH order n: (n+1)² coefficients per channel
    /// The RTI tools' HSH convention "hsh-rti"; "ptm" (from .ptm and relight folders); "rbf" or
    /// "bilinear" (relight folders: `table`).
    std::string basis = "hsh-rti";
    TabulatedLightBasis table;
    std::string format = "rexr";       ///< the file it came from: rexr, rti, ptm, relight-web
    int version = 2;                   ///< of a .rexr read (2 is written; 1: one part, full layout)
    std::string layout = "full";       ///< "full" (every coefficient) or "compact" (CompactModel)
    CompactModel compact;              ///< with layout "compact"
    std::vector<Vec3> light_directions;///< the sampled lights
    double sampled_cone_deg = 45.0;    ///< the largest sampled zenith angle
    std::vector<Vec3> sampled_hull;    ///< the sampled region: spherical convex hull (empty = the cone)
    double blend_width_deg = 15.0;     ///< α ramps 0→1 over this angle beyond the region
    Vec3 default_light{0, 0, 1};
    double fit_rmse = 0.0;             ///< RMSE of the fit on its own photos, 0–255 scale
    double regularization = 0.0;       ///< λ of the ridge penalty used
    double lambert_prior = 0.0;        ///< μ of the pull towards the Lambertian lobe
    /// "lin_rec709" (scene-linear, what fit writes) or "sRGB": display-encoded values as
    /// the RTI tools fit them from JPEGs; such files relight clamped to [0, 1] as RTIViewer does.
    std::string color_space = "lin_rec709";
    std::string input_colorspace;      ///< how the photos were decoded (e.g. "capture (OCIO …)")
    bool float_coefficients = false;   ///< half by default (full layout)
    /// Near-field fits: the surface the light was evaluated on, heights in mm above the
    /// plane z = 0 on a grid of height_grid_w × height_grid_h pixel positions (empty = the plane).
    int height_grid_w = 0, height_grid_h = 0;
    /// The size of a pixel on the object (mm), when the capture knew its field width; 0 = unknown.
    double pixel_mm = 0.0;
    /// An optional height part (one float channel Z, from `screenlit shape --store`), in
    /// height_units ("mm" or "px").
    bool has_height = false;
    std::string height_units = "px";
    std::vector<float> height_grid_mm;
    /// The overview part's level L (0 = none): the model (planes or coefficients, normal, albedo,
    /// height) as the means of 2^L × 2^L blocks of the stored values, normal renormalised,
    /// ceil(width/2^L) × ceil(height/2^L) pixels: what a viewer reads first. RexrWriter writes one
    /// for every image larger than kRexrOverviewSide a side, at RexrOverviewLevel (whatever the
    /// header it is given says); readers set it from the file.
    int overview_level = 0;
    /// Cast shadows (horizon.h): the horizon part's azimuths (0 = none). A writer given a value
    /// > 0 expects the horizon from its caller (RexrWriter::SetCastShadows), who may still decide
    /// to store none; readers set it from the file. The Lambertian term of relit and lambert
    /// modes is then multiplied by the light's visibility.
    int horizon_azimuths = 0;
    /// What the fit decided about cast shadows and why (screenlit:castShadows): "stored: …" or
    /// "none: …"; empty for files written before it or without a horizon asked for.
    std::string cast_shadows;
    /// An optional confidence part (one half channel C): per pixel the confidence in the normal,
    /// NormalConfidence of its standard error (photometric_stereo.h), in [0, 1].
    bool has_confidence = false;
    /// The horizon part's grid: ceil(width/2^L) × ceil(height/2^L) (L = RexrHorizonLevel, set by
    /// the writer and read from the file); bands read it upsampled bilinearly to the image's pixels.
    int horizon_level = 0;
    double shadow_softness_deg = 4.0;  ///< the visibility's ramp (screenlit:shadowSoftnessDeg)
    /// An optional reflectance part (reflectance.h; fits of shiny objects, version 3): per pixel a
    /// Blinn–Phong lobe (specular albedo R, G, B and exponent; exponent 0 = none) beside the
    /// albedo, and the coefficients then model what the lobe leaves: relit = the HSH (blended to
    /// Lambert beyond the sampled region, as always) + the lobe.
    bool has_reflectance = false;

    bool Tabulated() const { return basis == "rbf" || basis == "bilinear"; }
    int Terms() const {
        return basis == "ptm" ? 6 : Tabulated() ? 3 * (table.planes + 1) : (order + 1) * (order + 1);
    }
    bool DisplayEncoded() const { return color_space == "sRGB"; }
    bool Compact() const { return layout == "compact"; }
};

/// What a band read fills (RelightableReader::ReadBand); combine with |.
enum RexrPart : unsigned {
    kPartCoefficients = 1u,  ///< band.coeff, every term (a compact file's are expanded from its planes)
    kPartPlanes = 2u,        ///< band.planes as a compact file stores them, with the albedo they need
    kPartNormal = 4u,
    kPartAlbedo = 8u,
    kPartPreview = 16u,
    kPartHeight = 32u,       ///< band.height (only files with a height part; not in kPartAll)
    kPartHorizon = 64u,      ///< band.horizon (only files with a horizon part; not in kPartAll)
    kPartConfidence = 128u,  ///< band.confidence (only files with a confidence part; not in kPartAll)
    kPartReflectance = 256u, ///< band.reflectance (only files with a reflectance part; not in kPartAll)
    kPartAll = kPartCoefficients | kPartNormal | kPartAlbedo | kPartPreview,
};

/// Per-pixel data of a band of rows [y0, y0+rows), planar per quantity, row-major. Only the
/// vectors of the parts asked for are sized.
struct RexrBand {
    int y0 = 0, rows = 0, width = 0, terms = 0;
    int components = 0;          ///< K of `planes` (compact layout), else 0
    std::vector<float> coeff;    ///< [term][channel][pixel]: terms·3·rows·width
    std::vector<float> planes;   ///< [component][pixel] (compact layout)
    std::vector<float> normal;   ///< [axis][pixel]
    std::vector<float> albedo;   ///< [channel][pixel]
    std::vector<float> preview;  ///< [channel][pixel]
    std::vector<float> height;   ///< [pixel] (kPartHeight)
    std::vector<float> confidence; ///< [pixel] (kPartConfidence): the normal's confidence, [0, 1]
    /// [4][pixel] (kPartReflectance): the lobe's specular albedo R, G, B and exponent (0: no lobe)
    std::vector<float> reflectance;
    int azimuths = 0;            ///< of `horizon`
    std::vector<float> horizon;  ///< [azimuth][pixel]: horizon elevations in degrees (kPartHorizon)
    /// Sizes the vectors of `parts` (kPartPlanes needs components > 0, kPartHorizon azimuths_ > 0)
    /// and empties the others.
    void Resize(int y0_, int rows_, int width_, int terms_, int components_ = 0, unsigned parts = kPartAll,
                int azimuths_ = 0);
    size_t Pixels() const { return size_t(rows) * width; }
};

/// Any relightable image read band by band: a .rexr, or a .rti/.ptm/relight web folder
/// (rti_formats.h), which fill the same header and bands (their normal and albedo are
/// derived from the model). OpenRelightable() picks the reader from the file's magic.
class RelightableReader {
public:
    virtual ~RelightableReader() = default;
    virtual const RexrHeader& Header() const = 0;
    /// Reads rows [y0, y0+rows) into `band`: the parts asked for (readers of files without
    /// parts fill everything).
    virtual void ReadBand(int y0, int rows, RexrBand& band, unsigned parts = kPartAll) = 0;
    /// The whole overview (Header().overview_level > 0) into `band` (ceil(width/2^L) ×
    /// ceil(height/2^L); the parts asked for, never the preview). Error for files without one.
    virtual void ReadOverview(RexrBand& band, unsigned parts);
    /// The horizon grid as stored, as HorizonMap's codes (elevation / kHorizonStepDeg,
    /// azimuth-major): what a copy of the file hands to its writer. Empty without a horizon.
    virtual std::vector<uint8_t> ReadHorizonCodes() { return {}; }
};

/// The model's basis functions at light `l` (normalised) into w[0..h.Terms()): HSH in
/// the RTI convention, for "ptm" the biquadratic (lu², lv², lu·lv, lu, lv, 1), for "rbf" and
/// "bilinear" the tabulated functions interpolated as relight does (TabulatedLightBasis).
void ModelBasis(const RexrHeader& h, Vec3 l, double* w);

}  // namespace screenlit
