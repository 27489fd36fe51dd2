// SPDX-License-Identifier: MIT
// screenlit — the relightable EXR (.rexr): a valid OpenEXR file holding per-pixel HSH
// coefficients, the Lambertian normal and albedo, and an RGB preview. The layout is
// specified in docs/format.md; the reader validates every header value before it
// allocates anything.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "screenlit/vec3.h"

namespace screenlit {

constexpr int kRexrVersion = 1;
constexpr int kRexrMaxDimension = 65536;
constexpr int kRexrMaxHeightGrid = 1024;  ///< per side, of screenlit:heightGridSize

struct RexrHeader {
    int width = 0, height = 0;
    int order = 2;                     ///< HSH order n: (n+1)² coefficients per channel
    std::string basis = "hsh-rti";     ///< the RTI tools' HSH convention; "ptm" (read from .ptm only)
    std::string format = "rexr";       ///< the file it came from: rexr, rti, ptm, relight-web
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
    bool float_coefficients = false;   ///< half by default
    /// Near-field fits: the surface the light was evaluated on, heights in mm above the
    /// plane z = 0 on a grid of height_grid_w × height_grid_h pixel positions (empty = the plane).
    int height_grid_w = 0, height_grid_h = 0;
    std::vector<float> height_grid_mm;

    int Terms() const { return basis == "ptm" ? 6 : (order + 1) * (order + 1); }
    bool DisplayEncoded() const { return color_space == "sRGB"; }
};

/// Per-pixel data of a band of rows [y0, y0+rows), planar per quantity, row-major.
struct RexrBand {
    int y0 = 0, rows = 0, width = 0, terms = 0;
    std::vector<float> coeff;    ///< [term][channel][pixel]: terms·3·rows·width
    std::vector<float> normal;   ///< [axis][pixel]
    std::vector<float> albedo;   ///< [channel][pixel]
    std::vector<float> preview;  ///< [channel][pixel]
    void Resize(int y0_, int rows_, int width_, int terms_);
    size_t Pixels() const { return size_t(rows) * width; }
};

/// Streams a .rexr to disk band by band (scanline EXR, ZIP). Writes to a temporary
/// name; Finish() renames it into place. Destroying an unfinished writer removes it.
class RexrWriter {
public:
    RexrWriter(const std::string& path, const RexrHeader& header, bool force);
    ~RexrWriter();
    /// Bands must arrive in order, top to bottom.
    void WriteBand(const RexrBand& band);
    /// The fit RMSE is known only after the last band: it is patched into the (fixed
    /// size) float attribute screenlit:fitRMSE when the file is finished.
    void SetFitRmse(double rmse);
    /// Closes the file, patches the RMSE and renames it into place.
    void Finish();

private:
    struct Impl;
    std::unique_ptr<Impl> m;
};

/// Any relightable image read band by band: a .rexr, or a .rti/.ptm/relight web folder
/// (rti_formats.h), which fill the same header and bands (their normal and albedo are
/// derived from the model). OpenRelightable() picks the reader from the file's magic.
class RelightableReader {
public:
    virtual ~RelightableReader() = default;
    virtual const RexrHeader& Header() const = 0;
    /// Reads rows [y0, y0+rows) (all planes) into `band`.
    virtual void ReadBand(int y0, int rows, RexrBand& band) = 0;
};

/// Opens a .rexr (or any EXR with screenlit:* attributes) and reads bands.
class RexrReader final : public RelightableReader {
public:
    explicit RexrReader(const std::string& path);
    ~RexrReader() override;
    const RexrHeader& Header() const override;
    void ReadBand(int y0, int rows, RexrBand& band) override;

private:
    struct Impl;
    std::unique_ptr<Impl> m;
};

/// Cheap check: does the file start with the EXR magic number?
bool IsExrFile(const std::string& path);

}  // namespace screenlit
