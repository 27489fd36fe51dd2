// SPDX-License-Identifier: MIT
// screenlit — the RTI ecosystem's files: .rti (HSH 1.2), .ptm (PTM 1.1/1.2: RGB, LRGB and
// their JPEG-compressed variants) and relight's web format (info.json + plane_N.jpg).
// Readers fill the same RexrHeader/RexrBand as a .rexr, so relight, eval, info and the
// OIIO plugin take any of them; layouts in docs/format.md (after RTIViewer's universalrti.cpp and
// ptm.cpp readers, HP's PTM 1.2 format and relight's legacy_rti.cpp).
//
// Values: these files hold what the RTI tools fit from JPEGs, i.e. display-encoded
// (sRGB) values with coefficients in [0, 1] units (RTIViewer renders 255·Σ c·H and clamps).
// The readers keep those exact coefficients and tag the header "sRGB"; normal and albedo
// are derived from the model (a Lambertian least-squares fit over 37 directions within 60°
// of the zenith), since the files carry none.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "screenlit/rexr.h"

namespace screenlit {

constexpr int kRtiMaxDimension = 65536;
constexpr uint64_t kRtiMaxFileBytes = uint64_t(1) << 36;  ///< 64 GiB: larger is not a real file

enum class RelightableFormat { Unknown, Rexr, Rti, Ptm, RelightWeb };

/// What the file (or folder) is, from its first bytes (a folder or info.json: relight web).
RelightableFormat DetectRelightableFormat(const std::string& path);
const char* RelightableFormatName(RelightableFormat f);

/// Opens any relightable image: .rexr, .rti, .ptm or relight web (a folder holding
/// info.json, or the info.json). Throws Error "PATH: problem" for anything else.
std::unique_ptr<RelightableReader> OpenRelightable(const std::string& path);

/// Parses an in-memory .rti/.ptm (the fuzz targets' entry; `name` is used in errors).
std::unique_ptr<RelightableReader> ParseRtiBytes(std::vector<uint8_t> bytes, const std::string& name);
std::unique_ptr<RelightableReader> ParsePtmBytes(std::vector<uint8_t> bytes, const std::string& name);

/// Fills band.normal and band.albedo from its coefficients (Lambertian fit of the model)
/// and band.preview with the model under the header's default light.
void DeriveLambertian(const RexrHeader& h, RexrBand& band);
/// Fills band.preview: the model (pure, no blend) under the header's default light.
void FillPreview(const RexrHeader& h, RexrBand& band);

/// A source of coefficient bands in a target basis: fills coeff [term][channel][pixel]
/// (band.coeff of RexrBand layout) for rows [y0, y0+rows). Writers call it twice, once to
/// find each term's range and once to quantise.
using CoeffBandFn = std::function<void(int y0, int rows, std::vector<float>& coeff)>;

struct LegacyWriteInfo {
    int width = 0, height = 0;
    int terms = 9;                       ///< HSH: 4/9/16; PTM: 6
    std::string color_space = "sRGB";    ///< recorded in a '#screenlit' comment line (.rti)
    std::vector<Vec3> sampled_hull;      ///< ditto, with the cone and default light
    double sampled_cone_deg = 90.0, blend_width_deg = 15.0;
    Vec3 default_light{0, 0, 1};
    std::vector<Vec3> lights;            ///< relight web: info.json "lights"
    int jpeg_quality = 95;
    /// relight web: also a Deep Zoom pyramid per plane (plane_N.dzi + plane_N_files/L/C_R.jpg,
    /// 254-pixel tiles overlapping by 1), as published folders and openlime's deepzoom layout have.
    bool deepzoom = false;
};

/// Quantisation statistics a writer reports: how many coefficients it had to clip (0 by
/// construction: each term's range is its exact min/max) and the largest step.
struct QuantReport {
    uint64_t values = 0, clipped = 0;
    double max_step = 0.0;  ///< the largest quantisation step over the terms, [0, 1] units
    double lrgb_rmse = -1.0;  ///< .ptm LRGB: relit RMSE (0–255) of luminance × colour; −1: not LRGB
    double jpeg_rmse = -1.0;  ///< .ptm JPEG: relit RMSE (0–255) of the JPEG planes against the raw bytes
    uint64_t overflow_records = 0;  ///< .ptm JPEG
};

/// .rti HSH 1.2: per-term scale/bias from the exact range over all pixels and channels,
/// rounding (not truncation). Written atomically.
QuantReport WriteRti(const std::string& path, const LegacyWriteInfo& info, const CoeffBandFn& band, bool force);
/// How a .ptm is written: format "rgb" (PTM_FORMAT_RGB: a0..a5 per channel), "lrgb"
/// (PTM_FORMAT_LRGB: one set of luminance coefficients and a per-pixel colour) or "jpeg-lrgb"
/// (PTM_FORMAT_JPEG_LRGB: the LRGB planes as grayscale JPEGs at `quality`, predicted from one
/// another where that pays, every pixel more than `max_error` levels off repaired by an
/// overflow record; 0 = lossless).
struct PtmWriteOptions {
    std::string format = "rgb";
    int quality = 95;  ///< what HP's PTMfitter writes
    int max_error = 16;
};
/// .ptm 1.2 (coefficients in [0, 1] units ×255 in the file), written atomically. For LRGB the
/// report's lrgb_rmse is the relit RMSE (0–255, over the relit metric's directions) of the
/// luminance × colour factorisation against the per-channel coefficients; for JPEG, jpeg_rmse
/// that of the JPEG planes against the raw LRGB bytes.
QuantReport WritePtm(const std::string& path, const LegacyWriteInfo& info, const CoeffBandFn& band, bool force,
                     const PtmWriteOptions& opt = {});

/// relight web folder: info.json + plane_N.jpg (and with info.deepzoom their Deep Zoom pyramids),
/// HSH "rgb" (4 or 9 terms, relight's limit).
QuantReport WriteRelightWeb(const std::string& dir, const LegacyWriteInfo& info, const CoeffBandFn& band,
                            bool force);

}  // namespace screenlit
